#!/usr/bin/env bash
# A Dask cluster started by hand on this machine (one `dask scheduler`, one `dask worker` with N
# single-threaded processes), the `gearpd cases` grid run on it with --scheduler, then the same
# grid in one process; the rows must be identical. Both start with an empty compilation cache.
#
#     bash benchmarks/cluster_by_hand.sh [N_WORKERS]      # default 2
#
# Writes benchmarks/results/cluster_by_hand_<date>.json (or $OUT/… when $OUT is set).
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-2}"
results="${OUT:-benchmarks/results}"
mkdir -p "$results"
d=$(mktemp -d)
export GEARPD_CACHE_DIR=$d/cache_cluster      # the workers start with an empty cache
dask scheduler --port 0 --dashboard-address :0 --scheduler-file "$d/scheduler.json" \
    > "$d/scheduler.log" 2>&1 &
s=$!
trap 'kill $s ${w:-} 2>/dev/null || true; rm -rf "$d"' EXIT
for _ in $(seq 120); do [ -s "$d/scheduler.json" ] && break; sleep 0.5; done
addr=$(python -c "import json; print(json.load(open('$d/scheduler.json'))['address'])")
dask worker --scheduler-file "$d/scheduler.json" --nworkers "$n" --nthreads 1 \
    > "$d/worker.log" 2>&1 &
w=$!
grid=(--diameters-mm 4,5,6 --seeds 2 --settle 0.1 --duration 0.1 --no-progress)
t0=$(date +%s.%N)
gearpd cases "${grid[@]}" --out "$d/cluster.jsonl" --scheduler "$addr" > /dev/null
t1=$(date +%s.%N)
GEARPD_CACHE_DIR=$d/cache_serial gearpd cases "${grid[@]}" --out "$d/serial.jsonl" > /dev/null
t2=$(date +%s.%N)
python - "$d" "$n" "$t0" "$t1" "$t2" "$results/cluster_by_hand_$(date +%F).json" "${grid[*]}" <<'PY'
import datetime, json, os, sys
from gearpd_jax.design.cases import read_cases
d, n, t0, t1, t2, out, grid = sys.argv[1:]
timing = ("wall_time_s", "wall_parts_s", "compile_time_s", "particle_steps_per_s")
def key(r):
    return json.dumps({k: v for k, v in r.items() if k not in timing}, sort_keys=True, default=float)
a, b = read_cases(f"{d}/cluster.jsonl"), read_cases(f"{d}/serial.jsonl")
same = len(a) == len(b) and sorted(map(key, a)) == sorted(map(key, b))
wall = {"scheduler_by_hand": round(float(t1) - float(t0), 2), "serial": round(float(t2) - float(t1), 2)}
res = {"command": f"bash benchmarks/cluster_by_hand.sh {n}", "date": str(datetime.date.today()),
       "cpus": os.cpu_count(), "workers": int(n), "grid": grid, "cases": len(b), "wall_s": wall,
       "speedup": round(wall["serial"] / wall["scheduler_by_hand"], 3), "rows_identical": same}
print(json.dumps(res))
with open(out, "w") as fh:
    json.dump(res, fh, indent=1)
sys.exit(0 if same else 1)
PY
