"""Independent check of criterion (b)'s search optimum: seeds 4-11, not the search's 0-3."""
import json, sys, time
from gearpd_jax import setup_jax
setup_jax()
from gearpd_jax.design.objective import DesignSpec, evaluate_design
spec = DesignSpec(rpm=1200.0, load_class=4, seeds=tuple(range(4, 12)), duration=0.05,
                  config={"gear_preset": "xiao2016", "hole_depth_mm": 10.0})
rows = []
for x in [(5.099999448435854, 0.60937480982254, 0.6918766238048759), (5.0, 0.6, 0.7), (4.0, 0.6, 0.5)]:
    t0 = time.perf_counter()
    ev = evaluate_design(spec, *x)
    rows.append({"design": x, "seeds": list(spec.seeds), "dissipated_per_cycle_J": ev.dissipated_per_cycle_J,
                 "stderr_per_cycle_J": ev.stderr_per_cycle_J, "per_seed_J": ev.per_seed_J,
                 "n_particles": ev.n_particles, "capped": ev.capped, "settle_s": ev.settle_s,
                 "steady": ev.steady, "wall_s": time.perf_counter() - t0})
    print(json.dumps(rows[-1]), flush=True)
    json.dump({"script": "independent check, seeds 4-11", "rows": rows}, open(sys.argv[1], "w"), indent=1)
