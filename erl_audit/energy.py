"""Traction and battery energy (DESIGN §6) and the ERL-gated counterfactual stop.

P = (m·a + m·g·C_r + ½·ρ_air·C_dA·u²)·u; traction energy is ∫max(P, 0) dt; the battery
variant draws P/η_drive while driving and recovers P·η_regen while braking.

The acceleration is the log's odometry ``accel_mps2`` when it has one (a reader puts an
IMU's there only when its mounting is verified), else the smoothed derivative of the
logged speed: the slope of a least-squares line through the samples within
:data:`SMOOTH_WINDOW_S` around each one (:func:`local_linear_fit`), so sensor noise is not
differentiated and clipped into energy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from erl_audit.config import AuditConfig
from erl_audit.model import DriveLog
from erl_audit.numbers import count_words
from erl_audit.smoothing import SMOOTH_WINDOW_S, local_linear_fit

__all__ = [
    "SMOOTH_WINDOW_S",
    "SPEED_DERIVATIVE",
    "acceleration",
    "acceleration_source",
    "battery_energy_j",
    "fallback_stop",
    "local_linear_fit",
    "power_w",
    "traction_energy_j",
]

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

SPEED_DERIVATIVE = (
    f"the smoothed derivative of the odometry speed (least-squares line over {SMOOTH_WINDOW_S:g} s)"
)


def acceleration(t_ns: I64, u: F64, given: F64 | None) -> tuple[F64, str]:
    """The acceleration for energy and where it came from (see the module docstring); a
    given column's missing values are filled from the smoothed speed derivative."""
    ts = (
        (np.asarray(t_ns, dtype=np.int64) - int(t_ns[0])).astype(np.float64) / 1e9
        if len(t_ns)
        else np.zeros(0)
    )
    slope = local_linear_fit(ts, u)[1]
    if given is None:
        return slope, SPEED_DERIVATIVE
    fin = np.isfinite(given)
    if fin.all():
        return np.asarray(given, dtype=np.float64), "the log's odometry accel_mps2"
    k = int((~fin).sum())
    return np.where(fin, given, slope), (
        f"the log's odometry accel_mps2; {count_words(k, 'missing value')} from {SPEED_DERIVATIVE}"
    )


def power_w(u: F64, a: F64, config: AuditConfig) -> F64:
    m = config.mass_kg
    force = (
        m * a + m * config.g_mps2 * config.c_r + 0.5 * config.rho_air_kgpm3 * config.c_da_m2 * u**2
    )
    return force * u


def _integrate(p: F64, t_s: F64) -> float:
    if len(t_s) < 2:
        return 0.0
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t_s)))


def traction_energy_j(t_s: F64, u: F64, a: F64, config: AuditConfig) -> float:
    """∫max(P, 0) dt, trapezoid over the samples."""
    return _integrate(np.maximum(power_w(u, a, config), 0.0), t_s)


def battery_energy_j(t_s: F64, u: F64, a: F64, config: AuditConfig) -> float:
    """∫(P/η_drive if P > 0 else P·η_regen) dt."""
    p = power_w(u, a, config)
    return _integrate(np.where(p > 0, p / config.eta_drive, p * config.eta_regen), t_s)


def acceleration_source(log: DriveLog) -> str:
    """Where the energy's acceleration comes from in this log (for the manifest)."""
    odo = log.get("odometry")
    if odo is None:
        return SPEED_DERIVATIVE.replace("odometry speed", "belief's speed")
    acc = odo.get("accel_mps2")
    given = None if acc is None else np.asarray(acc, dtype=np.float64)
    return acceleration(odo.t_ns, odo.f("speed_mps"), given)[1]


@dataclass(frozen=True)
class Stop:
    """A constant-deceleration stop from (s0, u0) at t0, sampled at dt."""

    t_s: F64
    s_m: F64
    u_mps: F64
    a_mps2: F64
    rest_s_m: float
    duration_s: float


def fallback_stop(s0: float, u0: float, config: AuditConfig, dt_s: float = 0.02) -> Stop:
    """Brake at a_fallback from speed u0 to rest: travels u0²/(2·a_dec)."""
    a_dec = config.a_dec_mps2
    u0 = max(u0, 0.0)
    dur = u0 / a_dec
    t = np.linspace(0.0, dur, max(2, int(np.ceil(dur / dt_s)) + 1))
    u = np.maximum(u0 - a_dec * t, 0.0)
    s = s0 + u0 * t - 0.5 * a_dec * t**2
    a = np.full(len(t), -a_dec)
    return Stop(t, s, u, a, s0 + u0**2 / (2 * a_dec), dur)
