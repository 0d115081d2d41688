"""Native-kernel throughput on a settled bed (the design study's costly case), A/B-able.

The loose-bed figures of ``throughput.py`` flatter a kernel: the study's 1 mm beds settle into
~3 contacts per sphere within a few ms, and the contact law then dominates. This script settles
``gearpd sweep``'s default case (15 × 30 mm hole, ψ 0.6, gear excitation) for ``--settle``
seconds once, saves that state (``--state``), and times ``run_blocks`` from it: the best of
``--reps`` runs of ``--blocks`` pair-list blocks, in particle-steps per CPU second (this VM's wall
times vary by up to 2× between runs; the CPU time of the one busy thread is steadier).

To compare two kernels on the same state, run it twice with the same ``--state``, once with
``--kernel-source OLD.cc --cxxflags "..."`` (e.g. ``git show REV:gearpd_jax/_native/contacts.cc``
with that revision's flags) — every run prints a checksum of the final state, equal to rounding
between correct kernels.

    python benchmarks/settled_bed.py --diameter-mm 1 --out benchmarks/results/settled_bed.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--diameter-mm", type=float, default=1.0, help="sphere diameter (default 1)")
    ap.add_argument("--settle", type=float, default=0.012, help="settling time, s (default 0.012)")
    ap.add_argument("--blocks", type=int, default=20, help="pair-list blocks per timed run (default 20)")
    ap.add_argument("--reps", type=int, default=12, help="timed runs; the best is reported (default 12)")
    ap.add_argument("--state", default=None, help="settled state file (.npz): loaded if it exists, "
                    "else written (default: /tmp/gearpd_settled_<d>mm.npz)")
    ap.add_argument("--kernel-source", default=None, help="another contacts.cc to build and time")
    ap.add_argument("--cxxflags", default=None, help="compiler flags for it (space separated; "
                    "default: the library's)")
    ap.add_argument("--label", default=None, help="name of this run in the output (default: the source)")
    ap.add_argument("--out", default="benchmarks/results/settled_bed.json",
                    help="JSON file; this run is appended to its list (default: %(default)s)")
    args = ap.parse_args(argv)

    import jax
    import numpy as np

    import gearpd_jax as gp
    import gearpd_jax.engine.build as native

    if args.kernel_source:
        native._SRC = os.path.abspath(args.kernel_source)
    if args.cxxflags:
        native._FLAGS[:] = args.cxxflags.split()
    state_path = args.state or f"/tmp/gearpd_settled_{args.diameter_mm:g}mm.npz"
    if not os.path.exists(state_path):
        t0 = time.perf_counter()
        res = gp.simulate(gp.SimulationConfig(diameter_mm=args.diameter_mm, settle=args.settle,
                                              duration=0.0005, seed=0), progress=True)
        np.savez(state_path, every=res.model.rebuild_every,
                 **{f"a{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(res.state))})
        print(f"settled {args.settle * 1e3:g} ms in {time.perf_counter() - t0:.0f} s -> {state_path}")
    z = np.load(state_path)
    # the same case with no settling gives the model and a state of the same structure
    res = gp.simulate(gp.SimulationConfig(diameter_mm=args.diameter_mm, settle=0.0, duration=2e-5, seed=0),
                      progress=False, rebuild_every=int(z["every"]))
    leaves, tree = jax.tree.flatten(res.state)
    if len(leaves) != len([k for k in z.files if k.startswith("a")]) or any(
            np.shape(z[f"a{i}"]) != np.shape(x) for i, x in enumerate(leaves)):
        print(f"{state_path}: saved for another case or pair capacity; delete it to settle again",
              file=sys.stderr)
        return 2
    state = jax.tree.unflatten(tree, [jax.numpy.asarray(z[f"a{i}"]) for i in range(len(leaves))])
    model = res.model
    run = jax.jit(lambda m, s: gp.run_blocks(m, s, args.blocks))
    t0 = time.perf_counter()
    out = jax.block_until_ready(run(model, state))
    compile_s = time.perf_counter() - t0
    cpu, wall = [], []
    for _ in range(args.reps):
        t0, c0 = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(run(model, state))
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    s1 = out[0]
    steps = args.blocks * model.rebuild_every
    touching = int(np.sum(np.asarray(state.pairs.touching))) + int(np.sum(np.asarray(state.wall_touching)))
    row = {
        "label": args.label or (args.kernel_source or "library"),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.node()} {os.cpu_count()} cores",
        "diameter_mm": args.diameter_mm, "n": model.n, "settle_s": args.settle,
        "contacts_at_start": touching, "pair_slots": int(state.pairs.idx.size),
        "steps": steps, "reps": args.reps,
        "best_cpu_s": min(cpu), "best_wall_s": min(wall), "median_cpu_s": float(np.median(cpu)),
        "particle_steps_per_cpu_s": model.n * steps / min(cpu),
        "first_call_s": compile_s,
        "checksum_dissipated_J": float(s1.ledger.dissip_normal + s1.ledger.dissip_tangential),
        "checksum_pos0_m": float(s1.pos[0, 0]),
    }
    print(f"{row['label']}: N={model.n}, {touching} contacts, {steps} steps: best {min(cpu):.3f} CPU-s "
          f"(median {row['median_cpu_s']:.3f}) -> {row['particle_steps_per_cpu_s'] / 1e6:.2f} M "
          f"particle-steps per CPU-s; checksum {row['checksum_dissipated_J']:.15e} J")
    rows = []
    if os.path.exists(args.out):
        with open(args.out) as fh:
            rows = json.load(fh)
    rows.append(row)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
