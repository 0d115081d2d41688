"""The gear mesh as the DEM's excitation: driven-gear kinematics from the torsional model.

:func:`make_gear_excitation` solves the torsional model (:mod:`._torsional`) once, from rest, and
tabulates the driven gear's motion on a uniform grid covering DEM times [0, t_end]; DEM time 0
is gear time ``t_offset`` (default: 0.05 s after the end of the start-up, so the DEM starts in
the steady state). :class:`GearExcitation` then answers ``kinematics(t)`` inside the compiled
DEM loop by O(1) cubic Hermite interpolation of the table (angle with the speed as its slope,
speed with the acceleration as its slope; acceleration linear). The table stores deviations
from the nominal rotation, so precision does not degrade as the angle grows.

The excitation is the damping (driven) gear's rigid rotation: ``theta`` (rad), ``omega``
(rad/s), ``alpha`` (rad/s²), ``accel`` = 0 (the hole's centre moves only through the rotation;
its translational vibration is the carrier's business).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from gearpd_jax.dem.excitation import AbstractExcitation, Kinematics
from gearpd_jax.gear.geometry import _TRACER_ERRORS, _is_concrete
from gearpd_jax.gear.torsional import (
    RPM_TO_RAD_S,
    TorsionalParams,
    TorsionalSolution,
    check_rpm,
    solve_torsional,
)
from gearpd_jax.gear.torsional import load_torque as _load_torque
from gearpd_jax.gear.torsional import preset as _preset

#: Settling time after the start-up before DEM time 0, s.
SETTLE_TIME = 0.05
#: Largest grid spacing of the kinematics table, s (≥ 55 points per mesh-mode period).
MAX_GRID_DT = 5e-6


def _host_float(name: str, value) -> float:
    """A finite host-side float (grid sizes are static), else ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError, *_TRACER_ERRORS):
        raise ValueError(f"{name} must be a finite number of seconds, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number of seconds, got {value!r}")
    return v


class GearExcitation(AbstractExcitation):
    """Driven-gear rotation from a precomputed torsional solution (frozen PyTree).

    Attributes:
        omega_nominal: nominal driven speed Ω2 = Ω1 z1/z2, rad/s (array).
        dt: grid spacing of the table, s.
        dtheta: θ2(t_offset + t) − θ2(t_offset) − Ω2 t on the grid, rad, shape (n,).
        domega: ω2 − Ω2 on the grid, rad/s, shape (n,).
        alpha: angular acceleration on the grid, rad/s², shape (n,).
        theta0: gear angle at DEM t = 0, rad.
        nominal: host-side nominal speed (rad/s) for :meth:`nominal_omega` (static; ``None``
            when the table was built from a traced speed without ``nominal``).
    """

    omega_nominal: Array
    dt: Array
    dtheta: Array
    domega: Array
    alpha: Array
    theta0: Array
    nominal: float | None = eqx.field(static=True)

    def __init__(self, omega_nominal, dt, dtheta, domega, alpha, theta0=0.0, nominal=None):
        self.omega_nominal = jnp.asarray(omega_nominal, dtype=float)
        self.dt = jnp.asarray(dt, dtype=float)
        self.dtheta = jnp.asarray(dtheta, dtype=float)
        self.domega = jnp.asarray(domega, dtype=float)
        self.alpha = jnp.asarray(alpha, dtype=float)
        self.theta0 = jnp.asarray(theta0, dtype=float)
        if self.dtheta.ndim != 1 or self.dtheta.shape[0] < 2:
            raise ValueError(f"dtheta must be 1-D with >= 2 samples, got {self.dtheta.shape}")
        if not (self.domega.shape == self.alpha.shape == self.dtheta.shape):
            raise ValueError("dtheta, domega and alpha must have the same shape")
        if nominal is None and _is_concrete(self.omega_nominal):
            nominal = float(self.omega_nominal)
        # None rather than NaN: a static NaN never compares equal and would defeat jit caching.
        self.nominal = None if nominal is None else float(nominal)

    @property
    def t_end(self) -> Array:
        """Last DEM time covered by the table, s."""
        return self.dt * (self.dtheta.shape[0] - 1)

    def kinematics(self, t: Array) -> Kinematics:
        """Driven-gear kinematics at DEM time ``t`` (s); held at the table's ends outside it."""
        n = self.dtheta.shape[0]
        # No dtype=float here: a float32 model (the tables cast to float32) must stay float32.
        t = jnp.asarray(t)
        u = t / self.dt
        i = jnp.clip(jnp.floor(u), 0, n - 2).astype(jnp.int32)
        tau = jnp.clip(u - i, 0.0, 1.0)
        h = self.dt
        th0, th1 = self.dtheta[i], self.dtheta[i + 1]
        w0, w1 = self.domega[i], self.domega[i + 1]
        a0, a1 = self.alpha[i], self.alpha[i + 1]
        tau2, tau3 = tau * tau, tau * tau * tau
        h00 = 2 * tau3 - 3 * tau2 + 1
        h10 = tau3 - 2 * tau2 + tau
        h01 = -2 * tau3 + 3 * tau2
        h11 = tau3 - tau2
        dth = h00 * th0 + h10 * h * w0 + h01 * th1 + h11 * h * w1
        dw = h00 * w0 + h10 * h * a0 + h01 * w1 + h11 * h * a1
        alpha = (1.0 - tau) * a0 + tau * a1
        tc = jnp.clip(t, 0.0, self.t_end)
        theta = self.theta0 + self.omega_nominal * tc + dth
        omega = self.omega_nominal + dw
        return Kinematics(theta, omega, alpha, jnp.zeros((3,), dtype=omega.dtype))

    def nominal_omega(self) -> float:
        """Nominal driven-gear speed, rad/s (host float)."""
        if self.nominal is None:
            raise ValueError(
                "nominal_omega is unknown: build the excitation with nominal_rpm when rpm is traced"
            )
        return self.nominal

    @classmethod
    def from_solution(cls, sol: TorsionalSolution, omega_nominal, theta0=0.0, nominal=None):
        """Build the table from a solution sampled on a uniform grid starting at DEM t = 0."""
        n = sol.ts.shape[0]
        dt = (sol.ts[-1] - sol.ts[0]) / (n - 1)  # less rounding than ts[1] - ts[0]
        t = sol.ts - sol.ts[0]
        dtheta = sol.theta - sol.theta[0] - omega_nominal * t
        return cls(omega_nominal, dt, dtheta, sol.omega - omega_nominal, sol.alpha, theta0, nominal)


def make_gear_excitation(
    rpm,
    load_class=None,
    t_end=0.05,
    *,
    load_torque=None,
    preset: str | None = None,
    params: TorsionalParams | None = None,
    t_offset=None,
    dt: float | None = None,
    theta0=0.0,
    nominal_rpm: float | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-6,
    pitch_radius=None,
    hole_diameter=None,
    hole_depth=None,
    n_holes: int | None = None,
) -> GearExcitation:
    """Solve the torsional gear model and return the driven gear's motion as an excitation.

    Args:
        rpm: driving-gear speed, rev/min (array or float; differentiable).
        load_class: load class 1..7 of Table 3 (2, 4, 8, 16, 34, 60, 96 N·m); ignored when
            ``load_torque`` is given.
        t_end: DEM duration to cover, s (> 0).
        load_torque: driven-gear torque, N·m (array; differentiable), overrides ``load_class``.
        preset: ``"physical"`` (default) or ``"xiao2016"`` (see :func:`._torsional.preset`).
        params: explicit :class:`TorsionalParams` (overrides ``preset``).
        t_offset: gear time mapped to DEM t = 0, s (default: start-up time + 0.05 s = 0.15 s).
        dt: table spacing, s (default min(5 µs, mesh period / 400)).
        theta0: gear angle at DEM t = 0, rad.
        nominal_rpm: host value of ``rpm`` when ``rpm`` is traced (sets the solver's dtmax and
            :meth:`GearExcitation.nominal_omega`).
        rtol, atol: solver tolerances (see :func:`._torsional.solve_torsional`).
        pitch_radius, hole_diameter, hole_depth: the DEM cavity's geometry, m, applied to the
            driven gear's lightening holes (its inertia) so both models describe one gear;
            ``None`` keeps the gear's values (30 mm, 15 mm, 10 mm); ``n_holes``: their number
            (``None``: the gear's 8).

    Returns:
        :class:`GearExcitation` covering DEM times [0, t_end].

    Raises:
        ValueError: naming ``rpm``, ``load_class``, ``t_end``, ``t_offset``, ``preset`` or a
            hole argument.
    """
    check_rpm(rpm)
    if load_torque is None:
        if load_class is None:
            raise ValueError("load_class (1..7) or load_torque (N·m) is required")
        torque = _load_torque(load_class)
    else:
        torque = load_torque
    t_end = _host_float("t_end", t_end)
    if t_end <= 0:
        raise ValueError(f"t_end must be a positive number of seconds, got {t_end!r}")
    p = params if params is not None else _preset(preset)
    if any(v is not None for v in (pitch_radius, hole_diameter, hole_depth, n_holes)):
        gear = p.gear.with_holes(hole_diameter, pitch_radius, hole_depth, n_holes)
        p = eqx.tree_at(lambda q: q.gear, p, gear)
    if t_offset is None:
        t_offset = float(p.startup_time) + SETTLE_TIME
    t_offset = _host_float("t_offset", t_offset)
    if t_offset < 0:
        raise ValueError(f"t_offset must be a non-negative number of seconds, got {t_offset!r}")
    if nominal_rpm is None:
        if not _is_concrete(rpm):
            raise ValueError("nominal_rpm must be given when rpm is traced")
        nominal_rpm = float(rpm)
    g = p.gear
    fm = max(nominal_rpm, 1.0) * g.n_teeth_driving / 60.0
    if dt is None:
        dt = min(MAX_GRID_DT, 1.0 / (400.0 * fm))
    dt = _host_float("dt", dt)
    if dt <= 0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    n = math.ceil(t_end / dt - 1e-9) + 1  # tolerate t_end / dt = 4000.0000000000005
    ts = t_offset + dt * np.arange(n)
    # ~300 solver steps per mesh period are typical; keep the default budget unless longer.
    max_steps = max(200_000, int(600 * fm * (t_offset + t_end)))
    sol = solve_torsional(
        rpm, torque, p, ts=ts, rtol=rtol, atol=atol, nominal_rpm=nominal_rpm, max_steps=max_steps
    )

    ratio = g.n_teeth_driving / g.n_teeth_driven
    omega2 = jnp.asarray(rpm, dtype=float) * RPM_TO_RAD_S * ratio
    nominal = nominal_rpm * RPM_TO_RAD_S * ratio
    return GearExcitation.from_solution(sol, omega2, theta0=theta0, nominal=nominal)
