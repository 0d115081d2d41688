"""Torsional dynamics of the gear pair along the line of action, solved with diffrax.

Model (gear 1 drives, gear 2 is the damping gear; angles positive in each gear's own sense of
rotation). The dynamic transmission error (DTE) along the line of action is

.. math::  x = r_{b1}\\theta_1 - r_{b2}\\theta_2 ,

and the mesh force, with time-varying stiffness k(s), damping c, static transmission error
e(s) and total backlash b,

.. math::  F = k(s)\\, g_b(x - e(s)) + c\\, h_b(x - e(s))\\,(\\dot x - \\dot e(s)),
           \\qquad s = z_1\\theta_1/(2\\pi),

where :math:`g_b` is the dead-zone function of the backlash (g_b(δ) = δ for δ > 0, 0 in the
gap −b < δ < 0, δ + b on the back flank) and :math:`h_b` its contact indicator, both smoothed
over ``contact_smoothing`` metres (exactly linear for b = 0). The driven gear carries the
constant load torque :math:`T_L`:

.. math::  I_2\\ddot\\theta_2 = r_{b2} F - T_L .

The driving gear follows the motor's start-up profile :math:`\\theta_m(t)` — the smooth cubic
STEP of Adams, :math:`\\omega_m = \\Omega\\,\\sigma^2(3-2\\sigma)`, σ = t/t_ramp, t_ramp = 0.1 s as
in Xiao et al. (2016), Sec. 3.1 — either rigidly (θ1 = θm, the paper's Adams "motion"; default)
or through a drive shaft of torsional stiffness k_d (``drive_stiffness``):

.. math::  I_1\\ddot\\theta_1 = -k_d(\\theta_1-\\theta_m) - c_d(\\dot\\theta_1-\\dot\\theta_m) - r_{b1}F .

Mesh damping :math:`c = 2\\zeta\\sqrt{\\bar k\\, m_e}` with the mean mesh stiffness
:math:`\\bar k` and the mesh-mode mass :math:`m_e` (``GearPair.equivalent_mass``); ζ = 0.05 by
default (within the range 0.03–0.17 reported by Kasuba & Evans 1981). The gears start from
static equilibrium under the load at rest.

The state is scaled (DTE in µm, its rate in µm per mesh-mode radian) so one absolute tolerance
fits all components. Solver: ``diffrax.Kvaerno5`` (L-stable ESDIRK, the counterpart of Adams'
GSTIFF) with a PID step-size controller; ``dtmax`` limits steps to a fraction of the mesh period
so that no single/double transition is stepped over. Everything is jit-compatible and
differentiable (``RecursiveCheckpointAdjoint``) with respect to rpm, load torque and the
parameters (:class:`TorsionalParams`, :class:`~gearpd_jax.gear.geometry.GearPair`).

Presets: ``"physical"`` (the derived defaults above) and ``"xiao2016"`` (calibrated to the
paper's Adams results; see :func:`preset` and ``docs/gear.md``).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from gearpd_jax.gear.geometry import GearPair, _is_concrete
from gearpd_jax.gear.mesh import STIFFNESS_MODELS, MeshStiffness
from gearpd_jax.gear.paper import LOAD_CLASSES

RPM_TO_RAD_S = 2.0 * math.pi / 60.0

_X_REF = 1e-6  # m: DTE scale of the ODE state


def load_torque(load_class) -> float:
    """Driven-gear load torque (N·m) of a load class of Table 3 (1..7 -> 2..96 N·m).

    Raises:
        ValueError: naming ``load_class`` if it is not one of 1..7.
    """
    try:
        key = int(load_class)
        ok = key == load_class and not isinstance(load_class, bool)
    except (TypeError, ValueError):
        ok = False
    if not ok or key not in LOAD_CLASSES:
        raise ValueError(
            f"load_class must be one of {sorted(LOAD_CLASSES)} (Table 3), got {load_class!r}"
        )
    return LOAD_CLASSES[key]


def check_rpm(rpm) -> None:
    """ValueError naming ``rpm`` for a negative or non-finite concrete speed (tracers pass)."""
    if _is_concrete(rpm):
        v = np.asarray(rpm, dtype=float)
        if v.ndim != 0 or not np.isfinite(v) or v < 0:
            raise ValueError(f"rpm must be a finite non-negative scalar (rev/min), got {rpm!r}")


def _check_nonneg(name, value) -> None:
    if _is_concrete(value):
        v = np.asarray(value, dtype=float)
        if v.ndim != 0 or not np.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a finite non-negative scalar, got {value!r}")


def startup_profile(t, omega, t_ramp) -> tuple[Array, Array, Array]:
    """Motor angle (rad), speed (rad/s) and acceleration (rad/s²) of the Adams-style STEP
    start-up from rest to ``omega`` (rad/s) over ``t_ramp`` (s):
    :math:`\\omega_m = \\Omega\\,\\sigma^2(3 - 2\\sigma)`, σ = clip(t/t_ramp, 0, 1)."""
    t = jnp.asarray(t, dtype=float)
    s = jnp.clip(t / t_ramp, 0.0, 1.0)
    theta = omega * t_ramp * (s**3 - 0.5 * s**4) + omega * jnp.maximum(t - t_ramp, 0.0)
    w = omega * s**2 * (3.0 - 2.0 * s)
    a = omega / t_ramp * 6.0 * s * (1.0 - s)
    return theta, w, a


class TorsionalParams(eqx.Module):
    """Parameters of the torsional mesh model (frozen PyTree; arrays are differentiable).

    Attributes:
        gear: the :class:`GearPair`.
        damping_ratio: mesh damping ratio ζ (0.05).
        backlash: total backlash along the line of action, m (0: both flanks engaged, the
            standard centre distance of the paper's pair).
        contact_smoothing: smoothing length of the backlash dead zone, m (1e-8).
        ste_amplitudes: amplitudes of the static transmission error harmonics
            e(s) = Σ_h a_h sin(2π h s + φ_h), h = 1..H, m (zeros).
        ste_phases: their phases φ_h, rad.
        stiffness_scale: factor on k(s) (1 = as derived).
        transition_width: single/double transition smoothing, fraction of the base pitch (0.01).
        startup_time: duration of the STEP start-up of the motor, s (0.1).
        drive_stiffness: torsional stiffness of the drive shaft, N·m/rad; ``None`` (default)
            makes the driving gear follow the motor rigidly, as the Adams motion of the paper.
        drive_damping_ratio: damping ratio of the drive-shaft mode (0.05), used with
            ``drive_stiffness``.
        stiffness_model: ``"potential_energy"`` or ``"iso"`` (static).
    """

    gear: GearPair
    damping_ratio: Array
    backlash: Array
    contact_smoothing: Array
    ste_amplitudes: Array
    ste_phases: Array
    stiffness_scale: Array
    transition_width: Array
    startup_time: Array
    drive_stiffness: Array | None
    drive_damping_ratio: Array
    stiffness_model: str = eqx.field(static=True)

    def __init__(
        self,
        gear: GearPair | None = None,
        damping_ratio=0.05,
        backlash=0.0,
        contact_smoothing=1e-8,
        ste_amplitudes=(0.0,),
        ste_phases=None,
        stiffness_scale=1.0,
        transition_width=0.01,
        startup_time=0.1,
        drive_stiffness=None,
        drive_damping_ratio=0.05,
        stiffness_model: str = "potential_energy",
    ):
        if stiffness_model not in STIFFNESS_MODELS:
            raise ValueError(
                f"stiffness_model must be one of {STIFFNESS_MODELS}, got {stiffness_model!r}"
            )
        for name, v in (
            ("damping_ratio", damping_ratio),
            ("backlash", backlash),
            ("transition_width", transition_width),
            ("drive_damping_ratio", drive_damping_ratio),
        ):
            _check_nonneg(name, v)
        for name, v in (
            ("contact_smoothing", contact_smoothing),
            ("stiffness_scale", stiffness_scale),
            ("startup_time", startup_time),
        ):
            _check_nonneg(name, v)
            if _is_concrete(v) and float(v) == 0.0:
                raise ValueError(f"{name} must be positive, got {v!r}")
        if drive_stiffness is not None:
            _check_nonneg("drive_stiffness", drive_stiffness)
        amps = jnp.atleast_1d(jnp.asarray(ste_amplitudes, dtype=float))
        phases = (
            jnp.zeros_like(amps) if ste_phases is None else jnp.asarray(ste_phases, dtype=float)
        )
        if amps.ndim != 1 or phases.shape != amps.shape:
            raise ValueError(
                f"ste_phases must have the shape of ste_amplitudes {amps.shape}, got {phases.shape}"
            )
        self.gear = GearPair() if gear is None else gear
        self.damping_ratio = jnp.asarray(damping_ratio, dtype=float)
        self.backlash = jnp.asarray(backlash, dtype=float)
        self.contact_smoothing = jnp.asarray(contact_smoothing, dtype=float)
        self.ste_amplitudes = amps
        self.ste_phases = phases
        self.stiffness_scale = jnp.asarray(stiffness_scale, dtype=float)
        self.transition_width = jnp.asarray(transition_width, dtype=float)
        self.startup_time = jnp.asarray(startup_time, dtype=float)
        self.drive_stiffness = (
            None if drive_stiffness is None else jnp.asarray(drive_stiffness, dtype=float)
        )
        self.drive_damping_ratio = jnp.asarray(drive_damping_ratio, dtype=float)
        self.stiffness_model = stiffness_model

    @property
    def rigid_drive(self) -> bool:
        return self.drive_stiffness is None


def sawtooth_ste(drop, n_harmonics: int = 32, fundamental=0.0) -> tuple[Array, Array]:
    """Harmonic coefficients (amplitudes in m, phases in rad) of a tooth-entry static
    transmission error: a sawtooth that rises linearly over each mesh period and drops by
    ``drop`` (m) when a new tooth pair engages (integer mesh phase),
    :math:`e(s) = \\mathrm{drop}\\,(\\{s\\} - 1/2) = -\\mathrm{drop}\\sum_h \\sin(2\\pi h s)/(\\pi h)`,
    truncated at ``n_harmonics`` with Lanczos σ-factors (damping the Gibbs overshoot; the drop
    then takes about 1/n_harmonics of a mesh period), plus ``fundamental`` · sin(2πs) (m)."""
    h = np.arange(1, n_harmonics + 1)
    sigma = np.sinc(h / (n_harmonics + 1))
    amps = -jnp.asarray(drop, dtype=float) * jnp.asarray(sigma / (np.pi * h))
    amps = amps.at[0].add(jnp.asarray(fundamental, dtype=float))
    return amps, jnp.zeros(n_harmonics)


# The xiao2016 preset: see preset() for the reason behind each number. Fitted (Nelder-Mead on the
# four paper figures at 600 rpm, load classes 3 and 7) and rounded.
_XIAO2016_STE_DROP = 5.65e-6
_XIAO2016_STE_FUNDAMENTAL = -2.65e-6
_XIAO2016: dict[str, Any] = {
    "stiffness_model": "iso",
    "damping_ratio": 0.0165,
    "transition_width": 0.02,
}

PRESETS = ("physical", "xiao2016")


def preset(name: str | None = None, gear: GearPair | None = None) -> TorsionalParams:
    """Named parameter sets of the torsional model.

    ``"physical"`` (also ``None``): the physically derived defaults of :class:`TorsionalParams`
    (potential-energy stiffness, ζ = 0.05, no transmission error, rigid drive, no backlash).

    ``"xiao2016"``: calibrated so that the driven-gear motion at 600 rpm approaches the Adams
    results of Xiao et al. (2016), Sec. 3.2-3.3 (speed range within a mesh period, mean |α|, at
    load classes 3 and 7). Adams integrated rigid CAD gears touching through an IMPACT contact,
    not a tooth-compliance model; its traits are represented by these parameters (fitted by
    Nelder-Mead on the four figures, then rounded):

    * ``stiffness_model="iso"``: the IMPACT stiffness is not given; the ISO 6336 mesh stiffness
      c_γα·b (mean 5.27e8 N/m) puts the mesh mode at 3.36 kHz, which is what the paper's class-3
      ratio of mean |α| to speed range implies for a ringing mesh mode (ω ≈ π·|α|/Δω ≈ 2.1e4
      rad/s); the potential-energy stiffness (3.4e8 N/m) gives 2.7 kHz;
    * ``damping_ratio=0.0165``: IMPACT's damping ramps in over a penetration depth (0.1 mm by
      default) far larger than the µm mesh deflection, so little of it acts and the mesh mode
      rings through most of a mesh period;
    * a static transmission error :func:`sawtooth_ste` with a 5.65 µm drop at each tooth
      engagement plus a −2.65 µm mesh-frequency fundamental: the load-independent part of the
      paper's fluctuation (class 3 is already 135 °/s wide, class 7 only 2.7 times wider for 12
      times the load), a geometric error of the imported, faceted tooth profiles and of the
      contact jump at engagement;
    * ``transition_width=0.02``: abrupt contact switching, as a rigid-geometry contact has.

    Calibrated for the default :class:`GearPair` (10 mm deep holes); the ringing sits near the
    14th mesh harmonic, so a different inertia shifts the figures (30 mm deep holes: mean |α|
    −26 % at class 3).

    What it reaches (docs/gear.md has the table): mean |α| within 7 % at both classes, the speed
    range at class 3 too wide (≈230 vs 135 °/s) and at class 7 too narrow (≈290 vs 360 °/s).
    A linear model cannot widen the range twelve-fold in load while the mean acceleration grows
    by 15 % only; the paper's tooth separation and impacts (IMPACT is unilateral) are absent,
    and the mean driven speed is exactly the driving speed in steady state (the paper's 3587.9
    and 3598.6 °/s are kinematically impossible for a 1:1 pair in steady rotation).

    Raises:
        ValueError: naming ``preset`` for an unknown name.
    """
    if name is None or name == "physical":
        return TorsionalParams(gear=gear)
    if name == "xiao2016":
        amps, phases = sawtooth_ste(_XIAO2016_STE_DROP, 32, _XIAO2016_STE_FUNDAMENTAL)
        return TorsionalParams(gear=gear, ste_amplitudes=amps, ste_phases=phases, **_XIAO2016)
    raise ValueError(f"preset must be one of {PRESETS}, got {name!r}")


class TorsionalSolution(eqx.Module):
    """Torsional response sampled on ``ts`` (SI units; angles of the driven gear in its own
    sense of rotation).

    Attributes:
        ts: sample times, s, shape (n,).
        theta: driven-gear angle θ2, rad.
        omega: driven-gear speed, rad/s.
        alpha: driven-gear angular acceleration, rad/s² (from the equation of motion, not by
            differencing).
        dte: dynamic transmission error x = r_b1 θ1 − r_b2 θ2, m.
        mesh_force: dynamic mesh force along the line of action, N.
        stiffness: mesh stiffness k at the instantaneous mesh phase, N/m.
        driving_omega: driving-gear speed, rad/s.
        num_steps: accepted solver steps.
    """

    ts: Array
    theta: Array
    omega: Array
    alpha: Array
    dte: Array
    mesh_force: Array
    stiffness: Array
    driving_omega: Array
    num_steps: Array


class _Model(NamedTuple):
    """Quantities fixed for one solve (traced), shared by the RHS and the outputs."""

    k: MeshStiffness
    kscale: Array
    c: Array
    rb1: Array
    rb2: Array
    i1: Array
    i2: Array
    z1: int
    omega: Array
    t_ramp: Array
    torque: Array
    backlash: Array
    eps: Array
    ste_a: Array
    ste_p: Array
    harm: Array
    kd: Array | None
    cd: Array | None
    v_ref: Array


def _build(rpm, torque, p: TorsionalParams) -> _Model:
    g = p.gear
    rb1, rb2 = g.base_radii()
    i1, i2 = g.inertias()
    k = MeshStiffness(g, p.transition_width, p.stiffness_model)
    kbar = p.stiffness_scale * jnp.mean(k(jnp.arange(256, dtype=float) / 256))
    me = g.equivalent_mass(p.rigid_drive)
    c = 2.0 * p.damping_ratio * jnp.sqrt(kbar * me)
    if p.rigid_drive:
        kd = cd = None
    else:
        kd = p.drive_stiffness
        assert kd is not None  # set whenever the drive is not rigid
        cd = 2.0 * p.drive_damping_ratio * jnp.sqrt(kd * i1)
    harm = jnp.arange(1, p.ste_amplitudes.shape[0] + 1, dtype=float)
    return _Model(
        k=k,
        kscale=p.stiffness_scale,
        c=c,
        rb1=rb1,
        rb2=rb2,
        i1=i1,
        i2=i2,
        z1=g.n_teeth_driving,
        omega=jnp.asarray(rpm, dtype=float) * RPM_TO_RAD_S,
        t_ramp=p.startup_time,
        torque=jnp.asarray(torque, dtype=float),
        backlash=p.backlash,
        eps=p.contact_smoothing,
        ste_a=p.ste_amplitudes,
        ste_p=p.ste_phases,
        harm=harm,
        kd=kd,
        cd=cd,
        v_ref=_X_REF * jnp.sqrt(kbar / me),
    )


def _ste(m: _Model, phase):
    """Static transmission error e (m) and de/ds (m per base pitch) at mesh phase s."""
    arg = 2.0 * jnp.pi * m.harm * phase + m.ste_p
    return jnp.sum(m.ste_a * jnp.sin(arg)), jnp.sum(m.ste_a * 2.0 * jnp.pi * m.harm * jnp.cos(arg))


def _softplus(x):
    return jnp.logaddexp(x, 0.0)


def _mesh_force(m: _Model, theta1, omega1, x, v):
    """Mesh force F (N) and stiffness k (N/m) for driving angle/speed and DTE x, rate v."""
    phase = m.z1 * theta1 / (2.0 * jnp.pi)
    k = m.kscale * m.k(phase)
    e, de = _ste(m, phase)
    d = x - e
    dd = v - de * m.z1 * omega1 / (2.0 * jnp.pi)
    # Backlash dead zone, smoothed over eps; g(d) = d and h = 1 exactly when backlash = 0.
    gap = m.eps * (_softplus(d / m.eps) - _softplus(-(d + m.backlash) / m.eps))
    touch = jax.nn.sigmoid(d / m.eps) + jax.nn.sigmoid(-(d + m.backlash) / m.eps)
    return k * gap + m.c * touch * dd, k


def _unpack(m: _Model, t, y):
    """Physical driving angle/speed/accel(motor), DTE and its rate from the scaled state."""
    th_m, w_m, a_m = startup_profile(t, m.omega, m.t_ramp)
    x = y[0] * _X_REF
    v = y[1] * m.v_ref
    if m.kd is None:
        return th_m, w_m, a_m, x, v, 0.0 * x, 0.0 * x
    phi = y[2] * _X_REF / m.rb1
    dphi = y[3] * m.v_ref / m.rb1
    return th_m + phi, w_m + dphi, a_m, x, v, phi, dphi


def _rhs(t, y, m: _Model):
    th1, w1, a_m, x, v, phi, dphi = _unpack(m, t, y)
    f, _ = _mesh_force(m, th1, w1, x, v)
    a2 = (m.rb2 * f - m.torque) / m.i2
    if m.kd is None:
        a1 = a_m
        return jnp.stack([v / _X_REF, (m.rb1 * a1 - m.rb2 * a2) / m.v_ref])
    ddphi = (-m.kd * phi - m.cd * dphi - m.rb1 * f) / m.i1
    a1 = a_m + ddphi
    return jnp.stack(
        [
            v / _X_REF,
            (m.rb1 * a1 - m.rb2 * a2) / m.v_ref,
            m.rb1 * dphi / _X_REF,
            m.rb1 * ddphi / m.v_ref,
        ]
    )


def _outputs(m: _Model, t, y):
    th1, w1, _, x, v, _, _ = _unpack(m, t, y)
    f, k = _mesh_force(m, th1, w1, x, v)
    theta2 = (m.rb1 * th1 - x) / m.rb2
    omega2 = (m.rb1 * w1 - v) / m.rb2
    alpha2 = (m.rb2 * f - m.torque) / m.i2
    return theta2, omega2, alpha2, x, f, k, w1


def _initial_state(m: _Model) -> Array:
    # Static equilibrium at rest under the load: r_b2 F = T_L with F = k(0) x0 (+ STE offset).
    k0 = m.kscale * m.k(jnp.zeros(()))
    e0, _ = _ste(m, jnp.zeros(()))
    x0 = e0 + m.torque / (m.rb2 * k0)
    if m.kd is None:
        return jnp.stack([x0 / _X_REF, 0.0 * x0])
    phi0 = -m.rb1 * (m.torque / m.rb2) / m.kd
    return jnp.stack([x0 / _X_REF, 0.0 * x0, m.rb1 * phi0 / _X_REF, 0.0 * x0])


def solve_torsional(
    rpm,
    torque,
    params: TorsionalParams | None = None,
    *,
    ts,
    t_end=None,
    rtol: float = 1e-6,
    atol: float = 1e-6,
    dtmax_periods: float = 0.02,
    nominal_rpm: float | None = None,
    max_steps: int = 200_000,
    solver=None,
) -> TorsionalSolution:
    """Integrate the torsional model from rest (t = 0) and sample it at ``ts``.

    Args:
        rpm: driving-gear target speed, rev/min (array, differentiable).
        torque: driven-gear load torque, N·m (array, differentiable).
        params: :class:`TorsionalParams` (default: the physical preset).
        ts: sample times, s, increasing, shape (n,); the response between solver steps is the
            solver's dense interpolant.
        t_end: end of the integration, s (default ``ts[-1]``).
        rtol, atol: PID controller tolerances (atol on the scaled state: 1e-6 ≈ 1e-12 m).
        dtmax_periods: largest step as a fraction of the mesh period at ``nominal_rpm``.
        nominal_rpm: speed used for ``dtmax`` (default ``rpm``; give it when ``rpm`` is traced).
        max_steps: solver step budget.
        solver: a diffrax solver (default ``Kvaerno5()``).

    Returns:
        :class:`TorsionalSolution` at ``ts``.

    Raises:
        ValueError: naming ``rpm`` or ``torque`` for negative values.
    """
    check_rpm(rpm)
    _check_nonneg("torque", torque)
    p = preset() if params is None else params
    ts = jnp.asarray(ts, dtype=float)
    if nominal_rpm is None:
        if not _is_concrete(rpm):
            raise ValueError("nominal_rpm must be given when rpm is traced (it sets dtmax)")
        nominal_rpm = float(rpm)
    if t_end is None:
        t_end = ts[-1]
    fm = max(float(nominal_rpm), 1.0) * p.gear.n_teeth_driving / 60.0
    dtmax = jnp.asarray(dtmax_periods / fm)
    t_end = jnp.asarray(t_end, dtype=float)
    rpm = jnp.asarray(rpm, dtype=float)
    torque = jnp.asarray(torque, dtype=float)
    # Arrays, not Python floats, so that new values do not recompile.
    return _solve(rpm, torque, p, ts, t_end, jnp.asarray(rtol, dtype=float),
                  jnp.asarray(atol, dtype=float), dtmax, max_steps, solver)


@eqx.filter_jit
def _solve(rpm, torque, p, ts, t_end, rtol, atol, dtmax, max_steps, solver):
    m = _build(rpm, torque, p)
    solver = diffrax.Kvaerno5() if solver is None else solver
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_rhs),
        solver,
        t0=0.0,
        t1=t_end,
        dt0=dtmax * 0.1,
        y0=_initial_state(m),
        args=m,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(
            rtol=rtol, atol=atol, pcoeff=0.3, icoeff=0.4, dtmax=dtmax
        ),
        max_steps=max_steps,
    )
    out = jax.vmap(lambda t, y: _outputs(m, t, y))(sol.ts, sol.ys)
    return TorsionalSolution(sol.ts, *out, num_steps=sol.stats["num_accepted_steps"])


def steady_metrics(sol: TorsionalSolution, rpm, gear: GearPair, t_start) -> dict[str, Array]:
    """Steady-state figures of a solution over ``ts >= t_start`` (SI units).

    Returns a dict of arrays: ``mean_speed`` (rad/s), ``speed_min``/``speed_max`` over the last
    whole mesh period (rad/s), ``speed_std`` (rad/s, over the window), ``mean_abs_accel``
    (rad/s²), ``mean_force`` (N), ``mean_dte`` (m), ``mean_stiffness`` / ``min_stiffness`` /
    ``max_stiffness`` (N/m). Means are time averages on the (uniform) sample grid.
    """
    ts = np.asarray(sol.ts)
    sel = ts >= float(t_start) - 1e-12
    idx = np.nonzero(sel)[0]
    period = float(gear.mesh_period(rpm)) if float(rpm) > 0 else float(ts[-1] - t_start)
    last = idx[ts[idx] >= ts[idx[-1]] - period + 1e-12]
    w = sol.omega[idx]
    wl = sol.omega[last]
    return {
        "mean_speed": jnp.mean(w),
        "speed_min": jnp.min(wl),
        "speed_max": jnp.max(wl),
        "speed_std": jnp.std(w),
        "mean_abs_accel": jnp.mean(jnp.abs(sol.alpha[idx])),
        "mean_force": jnp.mean(sol.mesh_force[idx]),
        "mean_dte": jnp.mean(sol.dte[idx]),
        "mean_stiffness": jnp.mean(sol.stiffness[idx]),
        "min_stiffness": jnp.min(sol.stiffness[idx]),
        "max_stiffness": jnp.max(sol.stiffness[idx]),
    }
