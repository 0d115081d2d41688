"""The single-size 5 mm and 3 mm beds on the search's ensemble (design path, seeds 0-3, auto settle)."""
import json
import sys

from gearpd_jax import setup_jax

setup_jax()
from gearpd_jax.design.objective import DesignSpec, evaluate_design  # noqa: E402

spec = DesignSpec(rpm=1200.0, load_class=4, seeds=(0, 1, 2, 3), settle="auto", duration=0.05,
                  config={"gear_preset": "xiao2016"})
out = {}
for d in (5.0, 3.0):
    ev = evaluate_design(spec, d, 0.3, 0.7)
    out[f"{d:g} mm"] = {"value": ev.dissipated_per_cycle_J, "stderr": ev.stderr_per_cycle_J,
                        "steady": ev.steady, "settle_s": ev.settle_s, "n": ev.n_particles}
json.dump(out, open(sys.argv[1], "w"), indent=1)
print(out)
