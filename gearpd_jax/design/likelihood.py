"""What a likelihood-ratio (Girsanov) gradient would cost on the damper bed.

Add a white-noise acceleration of intensity σ (m s^-3/2 per translational component, and
σ_ω = σ √(m/I) rad s^-3/2 on the spins, so that both inject the same power) to every sphere.
For a design variable θ that enters the drift only (restitution, friction: no geometry and no
count), the derivative of the ensemble mean is E[(J − E J) S_θ] with the score
S_θ = Σ_k (∂a/∂θ)(x_k)·ΔW_k / σ, whose variance is (Itô isometry)

    E[S_θ²] = E ∫ Σ_i w_i (|∂a_i/∂θ|² + (I_i/m_i) |∂α_i/∂θ|²) dt / σ²,

a ∈ m/s² and α ∈ rad/s² the spheres' accelerations, w_i the slot weights. Only the direct
derivative of the accelerations at a fixed state is needed (no tangent propagation):
:func:`acceleration_derivative` takes it by forward mode through the contact law,
:func:`score_variance_rate` sums it as above. The noise's power, 3 σ² Σ w_i m_i (W), is
dissipated by the bed at steady state, so it biases the dissipation objective by about as much:
:func:`noise_for_bias` is the largest σ a relative bias β allows.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from gearpd_jax.dem.integrate import evaluate
from gearpd_jax.design.objective import INDEX, Prepared, design_model
from gearpd_jax.rollout import resolve_backend

#: The design variables the likelihood ratio applies to: they change forces, not the geometry
#: (a resized sphere changes every overlap at a fixed state) or the count (slot weights).
DRIFT_VARIABLES = ("restitution", "friction", "rolling_friction")


def _weights(model):
    return model.occupancy if model.occupancy is not None else jnp.ones(model.n,
                                                                         model.radius.dtype)


def acceleration_derivative(prep: Prepared, x, vary, state, angle):
    """∂a/∂θ (k, N, 3), m/s² per unit θ, and ∂α/∂θ (k, N, 3), rad/s² per unit θ, of one member's
    state held fixed, for the varied entries ``vary`` of design ``x`` (forward mode through the
    contact law; the native kernel's dual-number contacts where the preparation runs native)."""
    bad = [v for v in vary if v not in DRIFT_VARIABLES]
    if bad:
        raise ValueError(f"vary: {bad[0]!r} changes the geometry or the count at a fixed state; "
                         f"the likelihood ratio takes {DRIFT_VARIABLES}")
    x = jnp.asarray(x, float)
    idx = jnp.asarray([INDEX[v] for v in vary])
    backend = resolve_backend(prep.model, tangent="native")
    s = jax.lax.stop_gradient(state)

    def acc(xv):
        model = design_model(prep, x.at[idx].set(xv), angle)
        ev = evaluate(model, s.pos, s.vel, s.angvel, s.t, s.pairs, s.wall_xi, s.wall_touching,
                      s.carrier.z, s.carrier.zdot, backend)
        wm = jnp.maximum(_weights(model), 1e-12)[:, None]  # forces carry the slot weight
        return (ev.forces.force / (wm * model.mass[:, None]),
                ev.forces.torque / (wm * model.inertia[:, None]))

    xv = x[idx]
    basis = jnp.eye(xv.shape[0], dtype=xv.dtype)
    return jax.vmap(lambda t: jax.jvp(acc, (xv,), (t,))[1])(basis)


def score_variance_rate(prep: Prepared, x, vary, state, angle):
    """Σ_i w_i (|∂a_i/∂θ|² + (I_i/m_i) |∂α_i/∂θ|²) per varied entry (k,), (m/s²)² per unit θ²:
    the rate at which the score's variance grows at σ = 1, at this state."""
    da, dal = acceleration_derivative(prep, x, vary, state, angle)
    model = design_model(prep, jnp.asarray(x, float), angle)
    ratio = (model.inertia / model.mass)[None, :]
    return jnp.sum(_weights(model)[None, :] * (jnp.sum(da ** 2, -1) + ratio * jnp.sum(dal ** 2, -1)),
                   axis=1)


def noise_power(sigma: float, bed_mass: float) -> float:
    """Power (W) the noise injects: ½ m · 3σ² per sphere on translation and as much on spin."""
    return 3.0 * sigma ** 2 * bed_mass


def noise_for_bias(beta: float, dissipated_power: float, bed_mass: float) -> float:
    """The σ whose injected power is the fraction ``beta`` of the bed's dissipated power (W);
    ``bed_mass`` in kg."""
    for name, v in (("beta", beta), ("dissipated_power", dissipated_power),
                    ("bed_mass", bed_mass)):
        if not v > 0:
            raise ValueError(f"{name}: expected a positive value, got {v!r}")
    return math.sqrt(beta * dissipated_power / (3.0 * bed_mass))
