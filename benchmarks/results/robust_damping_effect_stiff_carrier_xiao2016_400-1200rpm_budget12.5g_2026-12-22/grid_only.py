"""The brute-force grid of this directory's search (same options, seeds and settles), run on
its own beside the search so that both finish in one session: `python grid_only.py OUT.json`."""
import argparse
import json
import sys
import time

from gearpd_jax import setup_jax

setup_jax()
from optimize._cli import add_arguments, problem_from_args, spec_from_args  # noqa: E402
from optimize._search import bruteforce  # noqa: E402

here = __file__.rsplit("/", 1)[0]
argv = ["--objective", "damping-effect", "--rpm", "400:1200:400", "--load-class", "4",
        "--aggregate", "pooled", "--max-added-mass-g", "12.5", "--diameter-mm", "5", "--fill",
        "0.4", "--seeds", "4", "--duration", "0.05", "--config", f"{here}/model.toml"]
p = argparse.ArgumentParser()
add_arguments(p)
args = p.parse_args(argv)
spec = spec_from_args(args)
problem = problem_from_args(args, spec)
t0 = time.perf_counter()
bf = bruteforce(problem.spec, {"diameter": 5.0, "fill": 0.4, "restitution": 0.7}, [3.0, 5.0, 7.0],
                [0.3, 0.5], progress=False, problem=problem)
bf["wall_s"] = time.perf_counter() - t0
bf["argv"] = argv
json.dump(bf, open(sys.argv[1], "w"), indent=1, default=str)
print(json.dumps({k: bf[k] for k in ("optimum_diameter_mm", "optimum_fill", "optimum_value",
                                     "cost_simulation_equivalents", "wall_s")}))
