"""What an audit returns: the per-tick timeline, approaches with metrics, findings, verdict.

These types are the contract between the core and everything that shows a result
(``reports``: HTML and Rerun; the fleet runner; ``audit.json``). Reports read them and
never recompute.

Timeline columns (one row per tick, see :data:`TIMELINE_COLUMNS`), all arrays of equal
length; times are int64 ns; NaN where a value does not exist at that tick.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np

from erl_audit.config import AuditConfig
from erl_audit.model import StopBar, Table

if TYPE_CHECKING:
    from erl_audit.evidence import Evidence

Severity = Literal["info", "minor", "major", "critical"]
SEVERITIES: tuple[Severity, ...] = ("info", "minor", "major", "critical")
SEVERITY_RANK: dict[str, int] = {s: i for i, s in enumerate(SEVERITIES)}

FindingKind = Literal[
    "revocation_required",
    "confirmed_revocation",
    "missed_revocation",
    "late_revocation",
    "spurious_revocation",
    "inadmissible_authority",
    "point_of_no_return",
    "bound_violation",
    "recorded_hazard",
    "data_quality",
    "configuration",
]
FINDING_KINDS: tuple[FindingKind, ...] = get_args(FindingKind)

#: what the recorded control did about a recomputed revocation (DESIGN §5)
Outcome = Literal["confirmed", "missed", "late", "required", "none"]
#: the residual components of r̄ (DESIGN §3.5), in the order of the timeline's shares
Component = Literal["positional", "semantic", "interaction"]
COMPONENTS: tuple[Component, ...] = get_args(Component)
#: the source inside a component that an attribution names
AttributionSource = Literal[
    "gnss",
    "lidar",
    "blackout",
    "timing_mismatch",
    "staleness",
    "phase_contradiction",
    "lead",
    "priority",
]
#: where the positions for clearance and crossings come from (DESIGN §6)
PositionSource = Literal["truth", "lidar", "gnss", "belief"]
#: how the audited signal group of an approach was chosen (one rule, :mod:`erl_audit.signals`)
GroupRule = Literal["stop_bar", "configured", "only_group", "unresolved", "no_spat"]
#: how a sensor's availability window max_age was set: configured, or the rate-based default
MaxAgeRule = Literal["configured", "auto"]
#: the integrity classes of a bound violation (DESIGN §5), as on a Stanford diagram
IntegrityClass = Literal["misleading", "hazardously_misleading", "misleading_while_unavailable"]
INTEGRITY_CLASSES: tuple[IntegrityClass, ...] = get_args(IntegrityClass)

Verdict = Literal["PASS", "REVIEW", "FAIL"]

#: authority codes in the timeline's ``authority`` / ``authority_recorded`` columns
AUTH_FALLBACK, AUTH_ECO, AUTH_MANUAL, AUTH_UNKNOWN = 0, 1, 2, -1
#: constraint codes in the timeline's ``constraint`` column
CONSTRAINT_NONE, CONSTRAINT_STOP_BAR, CONSTRAINT_LEAD = 0, 1, 2

TIMELINE_COLUMNS: dict[str, str] = {
    "t_ns": "tick time, absolute int64 ns",
    "approach": "index of the approach the tick belongs to (−1: before the first, none)",
    "s_hat_m": "belief ŝ along-track (1-D logs)",
    "x_hat_m": "belief x, local ENU (2-D logs)",
    "y_hat_m": "belief y, local ENU (2-D logs)",
    "u_mps": "speed u from odometry (or the belief's derivative)",
    "delta_gnss_m": "GNSS innovation of the latest available fix (NaN: unavailable)",
    "delta_lidar_m": "LiDAR innovation of the latest available pose (NaN: unavailable)",
    "r_pos_m": "positional residual (κ·σ_r in a blackout)",
    "s_timing": "semantic: timing mismatch indicator",
    "s_stale": "semantic: staleness indicator",
    "s_contra": "semantic: phase contradiction indicator",
    "s_sem": "semantic indicator s = max of the three",
    "rho_lead": "interaction: lead-vehicle indicator",
    "rho_priority": "interaction: priority request indicator",
    "rho": "interaction indicator ρ = max of the two",
    "r_env_m": "environment residual (s + ρ)·w_env·σ_r",
    "r_m": "total residual r = r_pos + r_env",
    "r_bar_m": "EMA-smoothed residual r̄",
    "r_bar_pos_m": "share of r̄ from r_pos (the EMA is linear: the three shares add to r̄)",
    "r_bar_sem_m": "share of r̄ from the semantic indicator",
    "r_bar_int_m": "share of r̄ from the interaction indicator",
    "tau": "trust τ = exp(−r̄/σ_r)",
    "bound_m": "trust-implied position bound σ_r·ln(1/τ)",
    "d_obs_m": "nearest active constraint D_obs (NaN: none)",
    "constraint": "kind of that constraint: 0 none, 1 stop bar, 2 braking lead",
    "dist_to_go_m": "stop bar minus ŝ (NaN: no stop bar)",
    "margin_m": "D_obs − ŝ − d_stop(u) (NaN: no active constraint)",
    "tau_adm": "Theorem 1 threshold exp(−margin/σ_r) (NaN: no active constraint)",
    "admissible": "τ ≥ τ_adm, or no active constraint",
    "authority": "recomputed authority: 1 eco, 0 fallback",
    "authority_recorded": "recorded control: 1 eco, 0 fallback, 2 manual, −1 unknown",
    "phase": "signal phase of the approach's signal group per the latest SPaT",
    "s_true_m": "truth along-track (NaN: no truth)",
    "error_m": "|truth − belief| (NaN: no truth)",
}


@dataclass(frozen=True)
class Attribution:
    """Which residual component drove τ down at a finding's onset, and which source in it."""

    component: Component
    source: AttributionSource
    shares: Mapping[str, float]  # component -> fraction of r̄ at the onset
    values: Mapping[str, float]  # the numbers behind it (innovations, indicators)
    #: component -> fraction of r̄ at the start of the look-back window (the rule: the
    #: component whose part of r̄ rose most over ``window_s`` before the onset)
    shares_before: Mapping[str, float] = field(default_factory=dict)
    #: component -> its part of r̄ in metres at the window start and at the onset
    parts_before_m: Mapping[str, float] = field(default_factory=dict)
    parts_m: Mapping[str, float] = field(default_factory=dict)
    window_s: float = 0.0


@dataclass(frozen=True)
class Finding:
    kind: FindingKind
    severity: Severity
    t_start_ns: int
    t_end_ns: int  # half-open [t_start, t_end)
    approach: int  # -1: the whole log
    sentence: str
    evidence: Mapping[str, float | int | str | bool | None] = field(default_factory=dict)
    attribution: Attribution | None = None
    #: the stretches the finding is about, half-open [start, end) ns, each covering flagged
    #: ticks only, when there are several; empty: [t_start_ns, t_end_ns) is the one stretch
    intervals: tuple[tuple[int, int], ...] = ()

    def spans(self) -> tuple[tuple[int, int], ...]:
        """The finding's stretches: ``intervals``, else the one [t_start_ns, t_end_ns)."""
        return self.intervals or ((self.t_start_ns, self.t_end_ns),)


@dataclass(frozen=True)
class Stop:
    """A halt: [t_start_ns, t_end_ns] with speed ≤ rest_speed, at along-track s_m (None:
    no along-track position)."""

    t_start_ns: int
    t_end_ns: int
    s_m: float | None


@dataclass(frozen=True)
class DriveMetrics:
    """The Table I columns and more, for the recorded drive or its ERL-gated counterfactual."""

    clearance_m: float | None  # stop bar − rest position (positive: halted before it)
    #: the rest (DESIGN §6): the last stop of the approach from which it did not move again
    #: before the approach ended, else where it was at the approach end (stopped False)
    rest_s_m: float | None
    rest_ns: int | None
    stopped: bool
    energy_traction_kj: float
    energy_battery_kj: float
    ran_red: bool
    min_gap_m: float | None
    #: when the drive crossed the stop bar on red (None: it did not)
    red_crossing_ns: int | None = None
    #: when the drive crossed the stop bar (None: it did not, inside the approach)
    bar_crossing_ns: int | None = None
    #: the signal phase then per the latest SPaT, "unknown" when that message was stale
    bar_crossing_phase: str | None = None
    #: every halt inside the approach (speed ≤ rest_speed), in time order
    stops: tuple[Stop, ...] = ()


STOP_PHASES: tuple[str, ...] = ("red", "yellow")


def crossed_on_stop_phase(phase: str | None) -> bool:
    """Whether a bar crossing whose fresh-SPaT phase was ``phase`` is a recorded hazard
    (red or yellow, DESIGN §5); ``ran_red`` is the red part of it."""
    return phase in STOP_PHASES


@dataclass(frozen=True)
class SignalChoice:
    """Which signal group an approach audits, and by which step of the one rule."""

    group: int | None
    chosen_by: GroupRule


@dataclass(frozen=True)
class SensorAvailability:
    """One sensor's availability window as the monitor used it (DESIGN §3.2): the effective
    max_age (configured, or the rate-based default resolved for this log) and the fraction of
    ticks on which the sensor was available."""

    name: str
    max_age_ns: int
    rule: MaxAgeRule
    available_fraction: float


@dataclass(frozen=True)
class ApproachResult:
    index: int
    stop_bar: StopBar | None
    t_start_ns: int
    t_end_ns: int
    tick_start: int
    tick_stop: int
    #: Table I trigger: first recomputed revocation while ŝ is still before the bar (with no
    #: stop bar: the first recomputed revocation)
    trigger_ns: int | None
    #: first recomputed revocation anywhere in the approach (drives the counterfactual)
    revocation_ns: int | None
    recorded_revocation_ns: int | None
    #: confirmed | missed | late | required (no control channel) | none
    outcome: Outcome
    recorded: DriveMetrics
    counterfactual: DriveMetrics | None
    min_tau: float
    time_below_tau_safe_s: float
    availability: Mapping[str, float]
    blackout_s: float
    time_to_alert_s: float | None
    position_source: PositionSource
    signal: SignalChoice = SignalChoice(None, "no_spat")

    @property
    def number(self) -> int:
        """The approach's number in every human-facing output (``index`` + 1)."""
        return self.index + 1


@dataclass
class AuditResult:
    """One audit. It does not hold the log: what the reports plot besides the timeline is
    in :attr:`evidence`, so a result loaded back from its artifacts
    (:func:`erl_audit.artifacts.load_result`) renders the same reports."""

    config: AuditConfig
    timeline: Table
    approaches: tuple[ApproachResult, ...]
    findings: tuple[Finding, ...]
    verdict: Verdict
    manifest: dict[str, object]
    evidence: Evidence
    #: which external sensors / indicators the log allowed to be computed
    semantic_available: bool = True
    notes: tuple[str, ...] = ()
    #: per sensor (gnss, lidar, lead): the availability window the monitor used
    sensors: Mapping[str, SensorAvailability] = field(default_factory=dict)
    #: ticks per integrity class over the whole log (the findings and the integrity diagram
    #: count these; all 0 without truth)
    integrity_ticks: Mapping[str, int] = field(default_factory=dict)

    @property
    def start_ns(self) -> int:
        return self.evidence.start_ns

    @property
    def end_ns(self) -> int:
        return self.evidence.end_ns

    @property
    def log_id(self) -> str:
        return self.evidence.log_id

    def seconds(self, t_ns: int | np.ndarray) -> float | np.ndarray:
        """Seconds since the log start (display only)."""
        if isinstance(t_ns, np.ndarray):
            return (t_ns - self.start_ns).astype(np.float64) / 1e9
        return (int(t_ns) - self.start_ns) / 1e9

    def worst(self) -> Severity:
        return max(
            (f.severity for f in self.findings), key=SEVERITY_RANK.__getitem__, default="info"
        )
