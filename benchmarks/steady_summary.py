"""Tables of steady-state cases: per operating point and diameter, the ensemble mean ± s.e. of
the dissipation per mesh cycle, the seeds, the settle reached, how many windows passed the
stationarity test, the wall time per case, and the best diameter with those tied within two
combined standard errors.

Reads ``gearpd cases`` rows files (JSON lines; rows with the same config are counted once) and
prints Markdown. No simulation.

    python benchmarks/steady_summary.py 'benchmarks/results/study_steady_2026-12-17/*.jsonl' \\
        'benchmarks/results/steady_state_shared_*2026-12-17.json.rows/auto_*.jsonl'
"""

from __future__ import annotations

import argparse
import collections
import json
import math

import numpy as np

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rows", nargs="+", help="rows files or glob patterns")
    p.add_argument("--min-seeds", type=int, default=1,
                   help="rank only diameters with at least this many seeds (the others are "
                        "listed as not ranked); default 1: every diameter")
    a = p.parse_args(argv)
    rows = {json.dumps(r["config"], sort_keys=True): r for r in gp.read_cases(a.rows)}
    groups = collections.defaultdict(list)
    for r in rows.values():
        c = r["config"]
        groups[(c["gear_preset"], r["rpm"], r["load_class"], r["diameter_mm"])].append(r)
    for op in sorted({k[:3] for k in groups}):
        print(f"\n**{op[0]}, {op[1]:g} rpm, load class {op[2]}**\n")
        print("| d (mm) | N | J per mesh cycle (mean ± s.e.) | seeds | settle (s) | steady windows |"
              " wall per case (s) |")
        print("|---|---|---|---|---|---|---|")
        stats, nseeds = {}, {}
        for k, rs in sorted(groups.items()):
            if k[:3] != op:
                continue
            x = np.array([r["dissipated_per_cycle_J"] for r in rs])
            se = x.std(ddof=1) / math.sqrt(len(x)) if len(x) > 1 else math.nan
            stats[k[3]] = (x.mean(), se)
            nseeds[k[3]] = len(x)
            st = [r["steady"] for r in rs]
            ts = [r["settle_s"] for r in rs]
            print(f"| {k[3]:g} | {rs[0]['n_particles']} | {x.mean():.3g} ± {se:.2g} | {len(x)} | "
                  f"{min(ts):.3f}–{max(ts):.3f} | {sum(1 for v in st if v)}/{len(st)} | "
                  f"{np.mean([r['wall_time_s'] for r in rs]):.0f} |")
        ranked = {d: v for d, v in stats.items() if nseeds[d] >= a.min_seeds}
        if not ranked:
            print(f"\nno diameter with {a.min_seeds} or more seeds: not ranked")
            continue
        best = max(ranked, key=lambda d: ranked[d][0])
        bm, bs = ranked[best]
        tied = [d for d, (m, s) in ranked.items()
                if d != best and not (abs(bm - m) > 2 * math.hypot(bs, s))]
        left = sorted(set(stats) - set(ranked))
        rule = "tied within 2 combined s.e." + (" (or one seed)" if a.min_seeds <= 1 else "")
        print(f"\nbest {best:g} mm; {rule}: "
              f"{', '.join(f'{d:g}' for d in tied) or 'none'}"
              + (f"; not ranked (fewer than {a.min_seeds} seeds): {', '.join(f'{d:g}' for d in left)}"
                 if left else ""))


if __name__ == "__main__":
    main()
