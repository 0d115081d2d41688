"""Can a likelihood-ratio (Girsanov) gradient work on the damper bed? Its variance, measured from
the engine's force derivatives along settled trajectories, against the noise it needs.

The estimator: add a white-noise acceleration of intensity σ (m s^-3/2, per translational
component; σ_ω = σ √(m/I) on the spins, so that both inject the same power) to every sphere.
For a design variable θ entering the drift only (restitution e, friction μ: no geometry, no
count), the derivative of the ensemble mean is E[(J − E J) · S_θ] with the score
S_θ = Σ_k (∂a/∂θ)(x_k) · ΔW_k / σ, and E[S_θ²] = E ∫ Σ_i (|∂a_i/∂θ|² + (I_i/m_i)|∂α_i/∂θ|²) dt / σ²
(Itô isometry). This script measures the integral I₁ (the score's variance at σ = 1: the
direct derivative of every sphere's acceleration with respect to θ at fixed state, by forward
mode through the engine's contact law, on states sampled every ``--every`` blocks of a steady
window) and combines it with two facts:

* all the power the noise injects, P = 3 σ² Σ m_i, is dissipated by the bed at steady state, so
  the objective (dissipation) moves by about P: a bias below a fraction β of the dissipated power
  P_d needs σ² ≤ β P_d / (3 Σ m);
* with J and S_θ nearly uncorrelated, one member's estimate has a standard deviation of about
  sd(J) √(I₁) / σ. I₁ is integrated over the measured window only: the score of an unbiased
  estimate must also cover the settle whose end state the design moves, so this is a lower
  bound on the variance.

The result: the per-seed spread of the likelihood-ratio estimate, relative to the reference
gradient (``benchmarks/steady_gradient_reference.py``'s summary), at the largest σ each β
allows, beside the central-difference estimator's on the same case.

    python benchmarks/likelihood_ratio_variance.py --reference DIR [--seeds 4] [--every 2]

Writes ``DIR/likelihood_ratio_variance.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from gearpd_jax import setup_jax
from gearpd_jax.design.likelihood import DRIFT_VARIABLES, noise_for_bias, score_variance_rate

setup_jax()

BIAS_FRACTIONS = (1e-3, 1e-2, 1e-1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reference", required=True,
                   help="result folder of benchmarks/steady_gradient_reference.py (its case, "
                        "settle and summary)")
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--every", type=int, default=2, help="sample a state every this many blocks")
    p.add_argument("--vary", default="restitution,friction")
    a = p.parse_args(argv)
    with open(os.path.join(a.reference, "summary.json")) as fh:
        ref = json.load(fh)
    case = ref["case"]
    vary = tuple(a.vary.split(","))
    missing = [v for v in vary if v not in ref["variables"] or v not in DRIFT_VARIABLES]
    if missing:
        p.error(f"--vary: {missing[0]!r} has no reference in {a.reference} or "
                "changes the geometry (the likelihood ratio takes restitution, friction)")

    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from gearpd_jax.design import estimators as E
    from gearpd_jax.design.objective import DesignSpec, check_bad, design_model, prepare

    spec = DesignSpec(rpm=case["rpm"], load_class=case["load_class"],
                      seeds=tuple(range(a.seeds)), settle=case["settle_s"],
                      duration=case["duration_s"], config={"gear_preset": case["gear_preset"]})
    x = jnp.asarray(case["design"], float)
    prep = prepare(spec, [tuple(case["design"])])

    @eqx.filter_jit
    def rates(states):  # (S, H, k)
        return jax.vmap(jax.vmap(lambda s, ang: score_variance_rate(prep, x, vary, s, ang),
                                 in_axes=(0, 0)), in_axes=(0, None))(states, prep.angles)

    settled = eqx.filter_jit(E.settled_states)
    advance = eqx.filter_jit(E.advance_states)
    t0 = time.perf_counter()
    states = settled(prep, x)
    samples = []
    for b in range(0, prep.meas_blocks, a.every):
        samples.append(np.asarray(rates(states)))
        n = min(a.every, prep.meas_blocks - b)
        states, res = advance(prep, x, states, n)
        check_bad(res.bad, "likelihood-ratio window")
    wall = time.perf_counter() - t0
    rate = np.stack(samples).sum(axis=2)  # (K, S, k): holes summed
    window = case["duration_s"]
    i1 = rate.mean(axis=0) * window  # (S, k): ∫ … dt over the window
    m0 = design_model(prep, x, prep.angles[0])
    w0 = m0.occupancy if m0.occupancy is not None else jnp.ones(m0.n)
    mass = float(jnp.sum(w0 * m0.mass))  # kg, the bed's (weighted slots)
    first = ref["variables"][vary[0]]  # the centre of the variables' own preparation
    j_cycle = first["centre_mean_J_per_cycle"]
    sd_j_cycle = first["centre_sd_seed_J_per_cycle"]
    p_diss = j_cycle / prep.mesh_period  # W
    out = {"case": case, "seeds": a.seeds, "every_blocks": a.every, "samples": len(samples),
           "wall_s": wall, "total_mass_kg": mass, "dissipated_power_W": p_diss,
           "dissipated_per_cycle_J": j_cycle, "sd_seed_per_cycle_J": sd_j_cycle,
           "variables": {}}
    for i, v in enumerate(vary):
        r = ref["variables"][v]
        fd = r["estimators"]["fd h"]
        rows = []
        for beta in BIAS_FRACTIONS:
            sigma = noise_for_bias(beta, p_diss, mass)
            sd_lr = sd_j_cycle * math.sqrt(float(i1[:, i].mean())) / sigma
            rel = sd_lr / abs(r["reference"])
            rows.append({"bias_fraction": beta, "sigma_m_s-1.5": sigma,
                         "velocity_noise_over_window_m_s": sigma * math.sqrt(window),
                         "sd_seed_per_cycle": sd_lr, "relative_sd_seed": rel,
                         "seeds_for_fd_sd_seed": (rel / fd["relative_sd_seed"]) ** 2})
        out["variables"][v] = {
            "fisher_at_sigma_1": float(i1[:, i].mean()),
            "fisher_at_sigma_1_per_seed": i1[:, i].tolist(),
            "reference": r["reference"], "reference_stderr": r["reference_stderr"],
            "fd_h_relative_sd_seed": fd["relative_sd_seed"], "by_sigma": rows}
        print(f"{v}: I₁ = {float(i1[:, i].mean()):.3e} (per seed {np.round(i1[:, i], 0)}); "
              + "; ".join(f"β {q['bias_fraction']:g}: σ {q['sigma_m_s-1.5']:.3g}, sd/|ref| "
                          f"{q['relative_sd_seed']:.3g} (fd {fd['relative_sd_seed']:.3g}: "
                          f"{q['seeds_for_fd_sd_seed']:.3g}× the seeds)" for q in rows),
              flush=True)
    path = os.path.join(a.reference, "likelihood_ratio_variance.json")
    out["command"] = " ".join(sys.argv)
    with open(path, "w") as fh:
        json.dump(out, fh, indent=2)
    print(f"wrote {path} ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
