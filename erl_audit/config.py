"""One frozen :class:`AuditConfig` with every default of the monitor spec (v1.1).

Defaults come from the paper where it gives them, else from the calibration on its
Table I (``reference/table1.md``). A config loads from and prints to TOML (flat keys);
every value is validated and an error names the key and the allowed range.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from erl_audit.errors import ConfigError

SPEC_VERSION = "1.1"


@dataclass(frozen=True)
class AuditConfig:
    # --- monitor (DESIGN §3) ---
    dt_s: float = 0.1
    sigma_r_m: float = 15.0
    kappa: float = 0.6
    gamma: float = 1.0
    w_env: float = 1.0
    alpha: float = 0.1
    #: per-sensor availability window; 0 = auto: max(0.5 s, 1.5 x median sample period)
    max_age_gnss_s: float = 0.0
    max_age_lidar_s: float = 0.0
    #: lead availability window; 0 = auto, as for the position sensors
    max_age_lead_s: float = 0.0
    # --- semantic indicator (DESIGN §4) ---
    t_s_s: float = 5.0
    stale_after_s: float = 2.0
    stale_span_s: float = 8.0
    #: signal group to audit when the log has no stop bar naming one (-1 = infer)
    signal_group: int = -1
    # --- interaction indicator ---
    g_min_m: float = 5.0
    lead_brake_mps2: float = -0.5
    # --- gate ---
    tau_safe: float = 0.45
    gate_policy: str = "latch"
    tau_restore: float = 0.6
    t_restore_s: float = 3.0
    approach_m: float = 300.0
    # --- admissibility (Theorem 1) ---
    a_fallback_mps2: float = -2.5
    t_r_s: float = 2.0
    eta_min_speed_mps: float = 0.5
    # --- findings ---
    revocation_tolerance_s: float = 0.5
    rest_speed_mps: float = 0.1
    # --- 2-D belief ---
    align_distance_m: float = 30.0
    # --- energy (DESIGN §6) ---
    mass_kg: float = 1800.0
    c_r: float = 0.010
    c_da_m2: float = 0.66
    rho_air_kgpm3: float = 1.2
    g_mps2: float = 9.81
    eta_drive: float = 0.90
    eta_regen: float = 0.70

    def __post_init__(self) -> None:
        _check(self)

    @property
    def a_dec_mps2(self) -> float:
        """Deceleration capacity of the fallback, |a_fallback|."""
        return abs(self.a_fallback_mps2)

    @property
    def alert_limit_m(self) -> float:
        """The alert limit AL = σ_r·ln(1/τ_safe): the trust-implied bound at τ = τ_safe
        (DESIGN §5), one value for the findings and the figures."""
        return float(self.sigma_r_m * np.log(1.0 / self.tau_safe))

    @property
    def blackout_can_revoke(self) -> bool:
        """Whether a total loss of external sensing alone can pull τ below τ_safe."""
        return self.kappa > math.log(1.0 / self.tau_safe)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_toml(self) -> str:
        """The configuration as TOML, each key after a comment with its meaning, unit and
        allowed range (``erl-audit config``); it loads back as the same configuration."""
        lines = [
            f"# erl-audit configuration (monitor spec v{SPEC_VERSION}). Every key is optional: a key left",
            "# out keeps its default. Load with --config FILE; ranges: [ ] closed, ( ) open.",
            tomli_w.dumps({"spec_version": SPEC_VERSION}).rstrip("\n"),
            "",
            "[audit]",
        ]
        for key, value in self.to_dict().items():
            lines.append(f"# {_key_doc(key)}")
            lines.append(tomli_w.dumps({key: value}).rstrip("\n"))
        return "\n".join(lines) + "\n"

    def with_values(self, **values: Any) -> AuditConfig:
        """A copy with some values changed (validated like any other)."""
        unknown = set(values) - {f.name for f in fields(self)}
        if unknown:
            raise ConfigError(sorted(unknown)[0], "is not a configuration key")
        return replace(self, **{k: _typed(k, v) for k, v in values.items()})

    @classmethod
    def from_mapping(cls, data: dict[str, Any]) -> AuditConfig:
        body = data.get("audit", data)
        if not isinstance(body, dict):
            raise ConfigError("audit", "must be a table of keys")
        body = {k: v for k, v in body.items() if k != "spec_version"}
        return cls().with_values(**body)

    @classmethod
    def from_toml(cls, path: str | Path) -> AuditConfig:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as err:
            raise ConfigError(str(path), f"cannot be read ({err.strerror})") from None
        except UnicodeDecodeError:
            raise ConfigError(str(path), "is not UTF-8 text") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(str(path), f"is not valid TOML ({err})") from None
        except RecursionError:
            raise ConfigError(str(path), "nests its arrays or tables too deep to read") from None
        return cls.from_mapping(data)


_FIELD_TYPES: dict[str, type] = {
    f.name: (int if f.type in ("int", int) else str if f.type in ("str", str) else float)
    for f in fields(AuditConfig)
}


def _typed(key: str, value: Any) -> Any:
    want = _FIELD_TYPES[key]
    if want is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if want is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if want is str and isinstance(value, str):
        return value
    raise ConfigError(key, f"must be a {want.__name__}, got {value!r}")


# (key, low, high, low_open, high_open): every numeric key, finite at both ends, so that each
# value in range keeps the monitor well-defined (no division by zero, no grid of 10^12 ticks,
# no stopping distance of 10^300 m); a test walks every key at both ends of its range.
_H = 3600.0  # an hour: the longest time window any key may set
_RANGES: tuple[tuple[str, float, float, bool, bool], ...] = (
    ("dt_s", 1e-3, 1.0, False, False),
    ("sigma_r_m", 0.01, 1e4, False, False),
    ("kappa", 0.0, 100.0, False, False),
    ("gamma", 0.0, 100.0, False, False),
    ("w_env", 0.0, 100.0, False, False),
    ("alpha", 0.0, 1.0, True, False),
    ("max_age_gnss_s", 0.0, _H, False, False),
    ("max_age_lidar_s", 0.0, _H, False, False),
    ("max_age_lead_s", 0.0, _H, False, False),
    ("t_s_s", 0.01, _H, False, False),
    ("stale_after_s", 0.0, _H, False, False),
    ("stale_span_s", 0.01, _H, False, False),
    ("signal_group", -1, 255, False, False),  # J2735 SignalGroupID 0..255; -1 = infer
    ("g_min_m", 0.0, 1000.0, False, False),
    ("lead_brake_mps2", -20.0, 0.0, False, True),
    ("tau_safe", 0.0, 1.0, True, True),
    ("tau_restore", 0.0, 1.0, True, False),
    ("t_restore_s", 0.0, _H, False, False),
    ("approach_m", 1.0, 1e5, False, False),
    ("a_fallback_mps2", -20.0, -0.1, False, False),
    ("t_r_s", 0.0, 60.0, False, False),
    ("eta_min_speed_mps", 0.01, 100.0, False, False),
    ("revocation_tolerance_s", 0.0, _H, False, False),
    ("rest_speed_mps", 0.001, 100.0, False, False),
    ("align_distance_m", 0.1, 1e5, False, False),
    ("mass_kg", 1.0, 1e6, False, False),
    ("c_r", 0.0, 1.0, False, False),
    ("c_da_m2", 0.0, 100.0, False, False),
    ("rho_air_kgpm3", 0.0, 10.0, False, False),
    ("g_mps2", 0.1, 100.0, False, False),
    ("eta_drive", 0.0, 1.0, True, False),
    ("eta_regen", 0.0, 1.0, False, False),
)


def _fmt(x: float) -> str:
    return "∞" if x == math.inf else "-∞" if x == -math.inf else f"{x:g}"


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"


def _check(cfg: AuditConfig) -> None:
    for key, lo, hi, lo_open, hi_open in _RANGES:
        v = getattr(cfg, key)
        if not isinstance(v, int | float) or isinstance(v, bool) or math.isnan(v):
            raise ConfigError(key, f"must be a number, got {v!r}")
        ok_lo = v > lo if lo_open else v >= lo
        ok_hi = v < hi if hi_open else v <= hi
        if not (ok_lo and ok_hi):
            raise ConfigError(key, f"must lie in {_interval(lo, hi, lo_open, hi_open)}, got {v!r}")
    from erl_audit.gate import POLICIES  # the registry lives with the policies

    if cfg.gate_policy not in POLICIES:
        raise ConfigError(
            "gate_policy", f"must be one of {sorted(POLICIES)}, got {cfg.gate_policy!r}"
        )
    if cfg.gate_policy == "hysteresis" and cfg.tau_restore <= cfg.tau_safe:
        raise ConfigError("tau_restore", f"must exceed tau_safe ({cfg.tau_safe}) for hysteresis")


#: what each key means (``erl-audit config`` prints it above the key, with unit and range)
_MEANINGS: dict[str, str] = {
    "dt_s": "tick period of the monitor grid",
    "sigma_r_m": "residual scale σ_r: τ = exp(−r̄/σ_r)",
    "kappa": "blackout penalty κ: r_pos = κ·σ_r when no position sensor is available",
    "gamma": "weight γ of the spread between sensors: r_pos = mean δ + γ·std δ",
    "w_env": "weight of the environment residual: r_env = (s + ρ)·w_env·σ_r",
    "alpha": "EMA smoothing factor α of the residual",
    "max_age_gnss_s": "GNSS availability window (0 = auto: max(0.5 s, 1.5 × median period))",
    "max_age_lidar_s": "LiDAR availability window (0 = auto: max(0.5 s, 1.5 × median period))",
    "max_age_lead_s": "lead availability window (0 = auto, as for the position sensors)",
    "t_s_s": "timing-mismatch scale T_s of the semantic indicator",
    "stale_after_s": "SPaT age from which it counts as stale",
    "stale_span_s": "SPaT staleness ramp: the indicator reaches 1 this long after stale_after_s",
    "signal_group": "signal group to audit when no stop bar names one (-1 = infer)",
    "g_min_m": "minimum gap g_min to a lead vehicle",
    "lead_brake_mps2": "lead acceleration below which the lead counts as braking",
    "tau_safe": "gate threshold τ_safe: authority is revoked at τ < τ_safe",
    "gate_policy": "gate policy: latch (the paper's) or hysteresis (restore after T_restore)",
    "tau_restore": "hysteresis: τ at or above which eco authority may be restored",
    "t_restore_s": "hysteresis: how long τ ≥ τ_restore must hold to restore",
    "approach_m": "an approach starts this far before its stop bar",
    "a_fallback_mps2": "deceleration of the fallback controller (negative)",
    "t_r_s": "reaction time t_r in the stopping distance u·t_r + u²/(2·a_dec)",
    "eta_min_speed_mps": "lowest speed used for the ETA to the stop bar",
    "revocation_tolerance_s": "a recorded revocation later than the gate by more is late",
    "rest_speed_mps": "speed below which the vehicle counts as stopped",
    "align_distance_m": "2-D belief: distance over which the route alignment is checked",
    "mass_kg": "vehicle mass (energy model)",
    "c_r": "rolling resistance coefficient (energy model)",
    "c_da_m2": "drag area c_d·A (energy model)",
    "rho_air_kgpm3": "air density (energy model)",
    "g_mps2": "gravitational acceleration (energy model)",
    "eta_drive": "drivetrain efficiency when driving (energy model)",
    "eta_regen": "recuperation efficiency when braking (energy model)",
}

#: unit of a key, from its suffix (longest first)
_UNITS: tuple[tuple[str, str], ...] = (
    ("_kgpm3", "kg/m³"),
    ("_mps2", "m/s²"),
    ("_mps", "m/s"),
    ("_m2", "m²"),
    ("_kg", "kg"),
    ("_m", "m"),
    ("_s", "s"),
)


def _key_doc(key: str) -> str:
    """ "meaning; unit: U; range: R" of one key (the comment ``to_toml`` writes above it)."""
    unit = next((u for suffix, u in _UNITS if key.endswith(suffix)), "")
    rng = next((_interval(*r[1:]) for r in _RANGES if r[0] == key), "")
    if key == "gate_policy":
        from erl_audit.gate import POLICIES

        rng = "one of " + ", ".join(sorted(POLICIES))
    elif key == "signal_group":
        rng = "an integer, -1 or a group id"
    head = _MEANINGS.get(key, key)
    return f"{head}; unit: {unit or 'none'}; range: {rng}"
