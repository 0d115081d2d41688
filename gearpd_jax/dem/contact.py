"""Contact laws: one vectorised pair kernel behind a small interface.

A law maps the contact geometry of P contacts (overlap, normal, relative velocities), their
effective properties and the tangential spring history to forces, torques, the updated
history and the stored elastic energy. Walls use the same kernel with R* = R_i, m* = m_i.

Sign conventions: ``n`` is the unit normal pointing from partner ``j`` to particle ``i``;
overlap ``δ > 0`` in contact; ``v_rel`` is the velocity of ``i``'s contact point relative to
``j``'s; forces returned act on ``i`` (``j`` gets the opposite).

Laws:
* :class:`HertzMindlin` — the standard DEM (LIGGGHTS ``hertz`` + ``tangential history``):
  F_n = k_n δ + γ_n δ̇, k_n = 4/3 E*√(R*δ), γ_n = −2√(5/6) β √(S_n m*), S_n = 2E*√(R*δ),
  k_t = 8G*√(R*δ), γ_t = −2√(5/6) β √(k_t m*), Coulomb cap as chosen by ``coulomb`` (below).
  The tensile end of the damped contact is kept (no clamp at F_n = 0, LIGGGHTS
  ``limitForce off``), which makes the restitution exactly e.
* :class:`LinearSpringDashpot` — the paper's Eq. 5: F_n = k δ + c δ̇ with k = 4/3 E*√R*
  (Eq. 15's constant used as a linear stiffness, N/m, as the paper does), c = 2ζ√(m* k),
  ζ = −β; k_s = γ k (Eq. 14), c_s = 2ζ√(m* k_s).
* :class:`TabulatedSpringDashpot` — Eq. 5 with the paper's Table 4 coefficients (law
  ``table4``, :mod:`gearpd_jax.dem.table4`): F_n = k_n δ + c_n δ̇, k_t = k_s, γ_t = c_s, the same
  for every contact of the bed. Its props carry the table's values in the linear law's slots:
  ``e_star`` = k_n (N/m), ``g_star`` = c_n (N·s/m), ``kt_ratio`` = k_s/k_n, and
  c_s = c_n / (k_s/k_n) (the table's own pattern); ``beta`` is unused.

Both: tangential spring ξ with history (ξ ← ξ rotated into the current tangent plane, its length
kept, + v_t dt; reset when the contact opens) and a Coulomb cap in one of two forms, the static
field ``coulomb`` (config ``tangential``):

* ``"trial"`` (default) — the whole trial force F_trial = −k_t ξ − γ_t v_t is tested against
  μ max(F_n, 0) and scaled: F_t = λ F_trial, ξ ← λ ξ (λ = min(1, μF_n/|F_trial|)); |F_t| ≤
  μ max(F_n, 0) always, no friction in tension.
* ``"liggghts"`` — LIGGGHTS 3.8 ``tangential_model_history.h``: the spring force F_s = −k_t ξ
  alone is tested against μ|F_n|; sliding (|F_s| > μ|F_n|) rescales ξ and F_s to the cone and
  F_t = F_s; sticking adds the damping, F_t = F_s − γ_t v_t. Friction persists in the tensile
  end (|F_n|), and while sticking |F_t| may exceed μ|F_n| by the damping (at the onset of an
  oblique impact, before the spring has loaded, F_t ≈ −γ_t v_t). Sharp, this reproduces LIGGGHTS
  to rounding (1e-12 on oblique sphere–wall impacts, ``benchmarks/oblique.py``): the form for
  comparisons with the peer.

Why ``"trial"`` is the default: it never exceeds the Coulomb cone, it is closer to the sliding
limit (against the rigid-body Coulomb impulse of gross sliding, μ(1 + e) m v_n, it overshoots the
rebound spin by ~1 % where ``"liggghts"`` does by ~4 %, e 0.7), and its force stays a
smooth function of the state across the stick–slip switch (below). Chung & Ooi's test 4 (alumina
on aluminium alloy, 3.9 m/s, μ 0.092) does not separate the forms: they differ by < 0.05 % from
20° and by up to 4.7 % in spin at 5°.

Both forms give F_t = μF_n in gross sliding while F_n > 0; in an oblique impact they differ by the
sticking phases (the damping) and the tensile end: on steel, d 5 mm, 1 m/s, e 0.7, μ 0.3 the
rebound spin by up to 8.2 % at 5–15° from the normal and 2.5 % at 85°, e_t by ≤ 2.2 % (0.12 % at
85°) (``benchmarks/results/oblique_2026-12-17.json``). Against the rigid-body Coulomb impulse of
gross sliding, μ(1 + e) m v_n, "trial" overshoots the spin by ~1 % and "liggghts" by ~4 % (e 0.7;
the tensile end and the damping of its sticking onset). One difference from LIGGGHTS remains in
both forms: ξ is rotated into the new tangent plane keeping its length, where LIGGGHTS projects
it (shorter by O(θ²) for a normal turning by θ in a step); on a flat wall the two coincide. Rolling
resistance by the constant directional torque model
T_r = −μ_r R* F_n ω̂_rel (Ai et al. 2011, model A), capped so that one step cannot reverse the
relative spin: |T_r| ≤ I* |ω_rel| / dt (I* the effective moment of inertia). Without the cap
the explicit scheme chatters around ω_rel = 0 and its tangent (the gradient) explodes; with it,
the torque is smooth in ω_rel (the cap is applied through the same smoothed saturation as the
Coulomb limit) and turns into a stable viscous stop near rest.

Smoothing (all static floats, 0 = sharp law):
* ``overlap_smoothing`` (m): the contact switch; δ is replaced by softplus_ε(δ).
* ``friction_smoothing`` (-): width ε of the regularised Coulomb saturation (see
  :func:`gearpd_jax.dem.smooth.smooth_saturation`): λ = μ|F_n| s(x) / |F|, x = |F| / (μ|F_n|) with
  F the tested force (F_s or F_trial); in the ``"liggghts"`` form the damping is added with the
  weight :func:`stick_weight` (x), the step [x ≤ 1] smoothed over the same ε, so that the force
  stays a smooth function of the state. Its slope in x across the stick–slip switch is then
  O(γ_t|v_t| / ε) (the damping switched off over a width ε), where the ``"trial"`` form's slope
  stays bounded (only its curvature is O(1/ε)): the price of LIGGGHTS' form for gradients.
"""

from __future__ import annotations

import abc
from typing import Any, NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from gearpd_jax.dem.smooth import safe_div, safe_norm, safe_pow, smooth_relu, smooth_saturation

_SQRT56 = (5.0 / 6.0) ** 0.5

COULOMB_FORMS = ("liggghts", "trial")
COULOMB_DEFAULT = "trial"  # why: the module docstring


def stick_weight(x, eps):
    """Weight of the sticking branch of the ``"liggghts"`` Coulomb cap: [x ≤ 1] smoothed.

    ``x = |k_t ξ| / (μ|F_n|)``. Sharp (eps = 0): 1 while the spring force is within the cone
    (sticking, LIGGGHTS adds the tangential damping), 0 when it slides. Smoothed: the
    hyperbolic step ``(1 + (1 - x) / sqrt((1 - x)² + eps²)) / 2``, the derivative of the soft
    minimum behind :func:`gearpd_jax.dem.smooth.smooth_saturation` (1 − O(eps²) at x = 0, 1/2 at
    x = 1, → 0 as x → ∞), so the damping fades out over the same width as the cap sets in.
    """
    if eps == 0.0:
        return (x <= 1.0).astype(jnp.result_type(x))
    u = 1.0 - x
    return 0.5 * (1.0 + u / jnp.sqrt(u * u + eps * eps))


class ContactGeometry(NamedTuple):
    """Per-contact kinematics: delta (P,) m, normal (P,3), v_rel (P,3) m/s, w_rel (P,3) rad/s."""

    delta: Array
    normal: Array
    v_rel: Array
    w_rel: Array


class ContactProps(NamedTuple):
    """Per-contact effective properties (P,) or broadcastable scalars.

    r_eff (m), m_eff (kg), e_star (Pa), g_star (Pa), kt_ratio (k_s/k_n of Eq. 14, linear law
    only), beta (≤ 0, from the restitution), mu (sliding friction), mu_roll (rolling friction),
    i_eff (effective moment of inertia, kg·m², for the rolling cap).
    """

    r_eff: Array
    m_eff: Array
    e_star: Array
    g_star: Array
    kt_ratio: Array
    beta: Array
    mu: Array
    mu_roll: Array
    i_eff: Array


class ContactOut(NamedTuple):
    """Forces on ``i`` (N), rolling torque on ``i`` (N·m), new history (m), energies (J).

    ``touching`` marks contacts with δ > 0 (for collision counting); ``active`` those whose
    history is kept (δ > -30 ε with smoothing, δ > 0 without).
    """

    f_el: Array
    f_nd: Array
    f_t: Array
    tq_roll: Array
    xi: Array
    u_n: Array
    u_t: Array
    touching: Array
    active: Array
    overlap_ratio: Array


class AbstractContactLaw(eqx.Module):
    """Interface: subclasses supply the normal and tangential stiffness/damping laws.

    Static fields: ``overlap_smoothing`` (m), ``friction_smoothing`` (-), ``rolling`` and
    ``coulomb``, the Coulomb cap: ``"trial"`` (default) or ``"liggghts"`` (module docstring);
    another value raises ``ValueError`` naming ``coulomb``.
    """

    overlap_smoothing: float = eqx.field(static=True, default=0.0)
    friction_smoothing: float = eqx.field(static=True, default=1e-3)
    rolling: bool = eqx.field(static=True, default=True)
    coulomb: str = eqx.field(static=True, default=COULOMB_DEFAULT)

    def __check_init__(self):
        if self.coulomb not in COULOMB_FORMS:
            raise ValueError(f"coulomb: expected one of {COULOMB_FORMS}, got {self.coulomb!r}")

    @abc.abstractmethod
    def coefficients(self, d, p: ContactProps):
        """Return (F_el, γ_n, k_t, γ_t, U_n) for effective overlap ``d`` ≥ 0."""

    def __call__(self, g: ContactGeometry, p: ContactProps, xi: Array, dt) -> ContactOut:
        eps = self.overlap_smoothing
        d = smooth_relu(g.delta, eps)
        active = g.delta > (-30.0 * eps if eps > 0 else 0.0)
        touching = g.delta > 0
        n = g.normal

        f_el_mag, gamma_n, k_t, gamma_t, u_n = self.coefficients(d, p)
        ddot = -jnp.sum(g.v_rel * n, axis=-1)  # overlap rate, > 0 on approach
        f_nd_mag = gamma_n * ddot
        fn = f_el_mag + f_nd_mag  # tensile end kept: may be < 0 as the contact opens

        # Tangential spring: rotate the history into the current tangent plane, keep its length.
        xi_norm0 = safe_norm(xi)
        xi_p = xi - jnp.sum(xi * n, axis=-1, keepdims=True) * n
        xi_p = xi_p * safe_div(xi_norm0, safe_norm(xi_p))[..., None]
        v_t = g.v_rel - jnp.sum(g.v_rel * n, axis=-1, keepdims=True) * n
        xi_trial = xi_p + v_t * dt
        f_damp = -gamma_t[..., None] * v_t
        liggghts = self.coulomb == "liggghts"
        if liggghts:  # the spring alone is capped at μ|F_n|; damping only while sticking
            f_trial = -k_t[..., None] * xi_trial
            limit = p.mu * jnp.abs(fn)
        else:  # "trial": the whole trial force is capped at μ max(F_n, 0)
            f_trial = -k_t[..., None] * xi_trial + f_damp
            limit = p.mu * jnp.maximum(fn, 0.0)
        f_trial_mag = safe_norm(f_trial)
        # λ = μF_n s(x) / |F_trial|, x = |F_trial| / (μ F_n): the smoothed Coulomb cap.
        x = safe_div(f_trial_mag, limit)
        lam = jnp.where(
            f_trial_mag > 0, safe_div(limit * smooth_saturation(x, self.friction_smoothing), f_trial_mag), 1.0
        )
        lam = jnp.where(limit > 0, lam, 0.0)
        f_t = lam[..., None] * f_trial
        if liggghts:
            stick = jnp.where(limit > 0, stick_weight(x, self.friction_smoothing), 0.0)
            f_t = f_t + stick[..., None] * f_damp
        xi_new = jnp.where(active[..., None], lam[..., None] * xi_trial, 0.0)
        u_t = 0.5 * k_t * jnp.sum(xi_new * xi_new, axis=-1)

        if self.rolling:
            w_norm = safe_norm(g.w_rel)
            cap = p.mu_roll * p.r_eff * jnp.maximum(fn, 0.0)
            mag = cap * smooth_saturation(safe_div(p.i_eff * w_norm / dt, cap), self.friction_smoothing)
            tq_roll = -(mag * safe_div(1.0, w_norm))[..., None] * g.w_rel
        else:
            tq_roll = jnp.zeros_like(f_t)

        mask = active[..., None]
        return ContactOut(
            f_el=jnp.where(mask, f_el_mag[..., None] * n, 0.0),
            f_nd=jnp.where(mask, f_nd_mag[..., None] * n, 0.0),
            f_t=jnp.where(mask, f_t, 0.0),
            tq_roll=jnp.where(mask, tq_roll, 0.0),
            xi=xi_new,
            u_n=jnp.where(active, u_n, 0.0),
            u_t=jnp.where(active, u_t, 0.0),
            touching=touching,
            active=active,
            overlap_ratio=jnp.where(touching, g.delta / p.r_eff, 0.0),
        )


class HertzMindlin(AbstractContactLaw):
    """Hertz–Mindlin with restitution-exact damping (LIGGGHTS ``hertz`` / ``tangential history``)."""

    def coefficients(self, d, p: ContactProps):
        sqrt_rd = safe_pow(p.r_eff * d, 0.5)
        s_n = 2.0 * p.e_star * sqrt_rd
        k_t = 8.0 * p.g_star * sqrt_rd
        f_el = 4.0 / 3.0 * p.e_star * sqrt_rd * d
        gamma_n = -2.0 * _SQRT56 * p.beta * safe_pow(s_n * p.m_eff, 0.5)
        gamma_t = -2.0 * _SQRT56 * p.beta * safe_pow(k_t * p.m_eff, 0.5)
        u_n = 8.0 / 15.0 * p.e_star * sqrt_rd * d * d
        return f_el, gamma_n, k_t, gamma_t, u_n


class LinearSpringDashpot(AbstractContactLaw):
    """The paper's linear spring–dashpot (Eq. 5) with k from Eq. 13/15 and damping from e."""

    def coefficients(self, d, p: ContactProps):
        k = 4.0 / 3.0 * p.e_star * jnp.sqrt(p.r_eff)
        zeta = -p.beta
        k_t = p.kt_ratio * k * jnp.ones_like(d)
        on = (d > 0).astype(d.dtype)
        gamma_n = 2.0 * zeta * jnp.sqrt(p.m_eff * k) * on
        gamma_t = 2.0 * zeta * jnp.sqrt(p.m_eff * k_t) * on
        return k * d, gamma_n, k_t, gamma_t, 0.5 * k * d * d


class TabulatedSpringDashpot(AbstractContactLaw):
    """The paper's Table 4 coefficients in Eq. 5 (module docstring: what the props carry)."""

    def coefficients(self, d, p: ContactProps):
        k = p.e_star * jnp.ones_like(d)
        k_t = p.kt_ratio * k
        on = (d > 0).astype(d.dtype)
        gamma_n = p.g_star * on
        gamma_t = p.g_star / p.kt_ratio * on
        return k * d, gamma_n, k_t, gamma_t, 0.5 * k * d * d


CONTACT_LAWS: dict[str, Any] = {"hertz": HertzMindlin, "linear": LinearSpringDashpot, "table4": TabulatedSpringDashpot}
