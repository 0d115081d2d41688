"""Per-case results of a fixed set of short cases, to show that a change moved no number.

Run it in two checkouts (e.g. before and after a refactor), then compare the two files:

    python benchmarks/equivalence.py run OUT.json           # in each checkout
    python benchmarks/equivalence.py compare A.json B.json  # worst relative difference

The cases cover both kernels' paths: Hertz–Mindlin under the gear excitation; a shaker with the
equivalent carrier and rolling friction; Table 4's law; the linear law in the paper's frame; the
LIGGGHTS Coulomb cap on the solid filling basis in float32; a two-seed design evaluation (the
design relaxation and its ensemble); and the batch over two speeds with its forward gradient
(the native dual-number block). Not a test: it only reports.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

CASES = [
    dict(diameter_mm=5.0, duration=0.004, settle=0.004),
    dict(diameter_mm=4.0, excitation="sine", carrier=True, duration=0.003, settle=0.003,
         rolling_friction=0.02),
    dict(diameter_mm=6.0, law="table4", duration=0.003, settle=0.003),
    dict(diameter_mm=6.0, law="linear", frame="paper", duration=0.003, settle=0.003),
    dict(diameter_mm=5.0, tangential="liggghts", fill_basis="solid", duration=0.003, settle=0.003,
         precision=32),
]


def run(out_path: str) -> None:
    import numpy as np

    import gearpd_jax as gp

    gp.setup_jax()
    from gearpd_jax.design.objective import DesignSpec, evaluate_design

    rows = []
    for c in CASES:
        r = gp.simulate(gp.SimulationConfig(**c), progress=False, log=lambda m: None)
        s = r.summary
        rows.append({"case": c, "dissipated_J": s["dissipated_J"], "collisions": s["collisions"],
                     "work_input_J": s["work_input_J"], "n": s["n_particles"],
                     "pos_sum": float(abs(r.state.pos).sum())})
        print(f"equivalence: {c}: {s['dissipated_J']['total']:.17g} J", file=sys.stderr)
    spec = DesignSpec(rpm=600.0, load_class=4, seeds=(0, 1), settle=0.002, duration=0.002,
                      config={"hole_depth_mm": 10.0})
    ev = evaluate_design(spec, 4.0, 0.6, 0.7)
    rows.append({"design": "4 mm, fill 0.6, e 0.7", "per_seed_J": [float(v) for v in ev.per_seed_J]})
    from gearpd_jax.design.batch import evaluate_speeds

    sb = evaluate_speeds(spec, [600.0, 1200.0], 4.0, 0.6, 0.7, grad="forward")
    rows.append({"speed batch": "600, 1200 rpm, forward gradient",
                 "dissipated_J": np.asarray(sb.dissipated_J).tolist(),
                 "grad_per_cycle": np.asarray(sb.grad_per_cycle).tolist()})
    with open(out_path, "w") as fh:
        json.dump(rows, fh, indent=1)
    print(f"equivalence: wrote {out_path}", file=sys.stderr)


def _flat(x, p=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _flat(v, f"{p}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _flat(v, f"{p}[{i}]")
    else:
        yield p, x


def compare(a_path: str, b_path: str) -> float:
    with open(a_path) as fa, open(b_path) as fb:
        a, b = json.load(fa), json.load(fb)
    if len(a) != len(b):
        raise SystemExit(f"equivalence: {len(a)} rows against {len(b)}")
    worst = 0.0
    for ra, rb in zip(a, b):
        xa, xb = dict(_flat(ra)), dict(_flat(rb))
        if xa.keys() != xb.keys():
            raise SystemExit(f"equivalence: different fields in {ra.get('case', ra)}")
        for k, x in xa.items():
            y = xb[k]
            if isinstance(x, (int, float)) and not isinstance(x, bool):
                rel = abs(x - y) / max(abs(x), 1e-300)
                worst = max(worst, rel)
                if rel > 0:
                    print(f"{k}: {x!r} vs {y!r} (relative {rel:.3g})")
            elif x != y:
                print(f"{k}: {x!r} vs {y!r}")
                worst = float("inf")
    print(f"worst relative difference over {len(a)} rows: {worst:.3g}")
    return worst


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("out")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    a = p.parse_args(argv)
    if a.cmd == "run":
        # checked here, not with gearpd_jax.outputs: the script also runs in older checkouts
        parent = os.path.dirname(os.path.abspath(a.out))
        if os.path.isdir(a.out) or not os.access(parent, os.W_OK | os.X_OK):
            p.error(f"out: cannot write the file {a.out!r}")
        run(a.out)
    else:
        compare(a.a, a.b)


if __name__ == "__main__":
    main()
