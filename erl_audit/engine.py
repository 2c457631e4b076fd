"""``audit(log, config) -> AuditResult``: the whole audit of one log.

Stages: the timeline (:mod:`erl_audit.timeline`), per-approach metrics and the ERL-gated
counterfactual (:mod:`erl_audit.metrics`), findings and the verdict
(:mod:`erl_audit.findings`), and the manifest.
"""

from __future__ import annotations

import datetime as _dt

import numpy as np

from erl_audit import __version__
from erl_audit.config import SPEC_VERSION, AuditConfig
from erl_audit.energy import acceleration_source
from erl_audit.evidence import build_evidence
from erl_audit.findings import build_findings, integrity_ticks, verdict_of
from erl_audit.metrics import approach_results
from erl_audit.model import DriveLog
from erl_audit.result import AUTH_FALLBACK, AuditResult
from erl_audit.timeline import compute


def recomputed_revocation_ns(log: DriveLog, config: AuditConfig | None = None) -> int | None:
    """The first tick of the first approach at which the recomputed gate revokes eco
    authority (before or after the stop bar), or None (also when there is no approach)."""
    cfg = config or AuditConfig()
    c = compute(log, cfg)
    if not c.approaches:
        return None
    a, b = c.approaches[0].bounds
    auth = c.timeline["authority"][a:b]
    hit = np.nonzero(auth == AUTH_FALLBACK)[0]
    return int(c.timeline.t_ns[a + int(hit[0])]) if len(hit) else None


def audit(log: DriveLog, config: AuditConfig | None = None) -> AuditResult:
    cfg = config or AuditConfig()
    c = compute(log, cfg)
    approaches = approach_results(log, c, cfg)
    findings = build_findings(log, c, approaches, cfg)
    notes: list[str] = []
    if not c.semantic_available:
        notes.append("The log has no SPaT channel: semantic monitoring was unavailable (s = 0).")
    if not log.has("gnss") and not log.has("lidar"):
        notes.append(
            "The log has no external position sensor: r_pos is the blackout penalty throughout."
        )
    manifest: dict[str, object] = {
        "tool": "erl-audit",
        "tool_version": __version__,
        "spec_version": SPEC_VERSION,
        "generated_at": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "input": {
            "path": log.meta.source_path,
            "sha256": log.meta.source_sha256,
            "log_id": log.meta.log_id,
            "vehicle_id": log.meta.vehicle_id,
            "scenario": log.meta.scenario,
            "variant": log.meta.variant,
            "start_ns": log.start_ns,
            "end_ns": log.end_ns,
            "rows": {k: len(v) for k, v in log.channels.items()},
        },
        "frame": log.frame,
        "belief_source": c.belief.source,
        "alignment": c.alignment,
        "energy_acceleration": acceleration_source(log),
        "channel_map": dict(log.meta.channel_map),
        "config": cfg.to_dict(),
        "extra": {k: v for k, v in log.meta.extra.items()},
    }
    # the availability windows and masks are the monitor's (one derivation: Computed)
    max_age = {k: a.max_age_ns / 1e9 for k, a in c.availability.items()}
    max_age["spat"] = cfg.stale_after_s
    evidence = build_evidence(
        log,
        cfg,
        c.timeline.t_ns,
        [a.signal.group for a in c.approaches],
        max_age,
        lead_available=c.available.get("lead"),
    )
    return AuditResult(
        config=cfg,
        timeline=c.timeline,
        approaches=approaches,
        findings=findings,
        verdict=verdict_of(findings),
        manifest=manifest,
        evidence=evidence,
        semantic_available=c.semantic_available,
        notes=tuple(notes),
        sensors=dict(c.availability),
        integrity_ticks=integrity_ticks(c, cfg),
    )
