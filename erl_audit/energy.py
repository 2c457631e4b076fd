"""Traction and battery energy (DESIGN §6) and the ERL-gated counterfactual stop.

P = (m·a + m·g·C_r + ½·ρ_air·C_dA·u²)·u; traction energy is ∫max(P, 0) dt; the battery
variant draws P/η_drive while driving and recovers P·η_regen while braking.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from erl_audit.config import AuditConfig

F64 = npt.NDArray[np.float64]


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
