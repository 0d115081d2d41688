"""Cases on a Dask cluster give the serial run's rows; a killed worker loses and repeats nothing."""

import json
import os
import signal
import threading
import time

import pytest

import gearpd_jax as gp
from gearpd_jax import cluster
from gearpd_jax.design.cases import read_cases, run_cases

# Timing fields differ between runs; NaNs in the stationarity details compare via JSON.
_TIMING = ("wall_time_s", "wall_parts_s", "compile_time_s", "particle_steps_per_s")
_BASE = gp.SimulationConfig(diameter_mm=5.0, hole_depth_mm=10.0, excitation="sine",
                            sine_freq=1000.0, sine_accel=500.0, settle=0.002, duration=0.002)


def _physics(row) -> str:
    return json.dumps({k: v for k, v in row.items() if k not in _TIMING}, sort_keys=True,
                      default=float)


def _by_case(rows) -> dict:
    return {json.dumps(r["config"], sort_keys=True): _physics(r) for r in rows}


def test_local_cluster_rows_equal_the_serial_rows(tmp_path):
    cfgs = [_BASE.replace(seed=s, rpm=r) for s in (0, 1) for r in (600.0, 900.0)]
    serial = run_cases(cfgs, out=tmp_path / "serial.jsonl", progress=False)
    dist = run_cases(cfgs, out=tmp_path / "cluster.jsonl", progress=False, workers=2)
    # the returned rows are in the order of the configs, the file's in the order they finished
    assert [r["config"] for r in dist] == [c.to_dict() for c in cfgs]
    assert [_physics(r) for r in dist] == [_physics(r) for r in serial]  # bitwise: same programs
    on_disk = read_cases(tmp_path / "cluster.jsonl")
    assert len(on_disk) == len(cfgs) and _by_case(on_disk) == _by_case(serial)
    # a rerun on the same file resumes: nothing runs again, nothing is appended
    again = run_cases(cfgs, out=tmp_path / "cluster.jsonl", progress=False, workers=2)
    assert [_physics(r) for r in again] == [_physics(r) for r in serial]
    assert len((tmp_path / "cluster.jsonl").read_text().splitlines()) == len(cfgs)


@pytest.fixture(scope="module")
def client():
    """One local cluster of 2 workers for the tests below (each worker compiles once)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as lc, Client(lc) as c:
        yield c


_SPEC_CONFIG = dict(hole_depth_mm=10.0, sine_freq=1000.0, sine_accel=500.0)


@pytest.mark.slow  # 40 s (run with -m slow)
def test_sweep_on_a_cluster_writes_the_serial_sweeps_rows(tmp_path, client):
    from gearpd_jax.design.sweeps import sweep
    from gearpd_jax.design.tables import read_sweep_csv

    kw = dict(excitation="sine", seeds=2, settle=0.002, duration=0.002, config=_SPEC_CONFIG,
              progress=False)
    serial = sweep(tmp_path / "serial.csv", [600.0, 900.0], [4.0, 5.0], **kw)
    dist = sweep(tmp_path / "cluster.csv", [600.0, 900.0], [4.0, 5.0], client=client, **kw)

    def table(rows):
        return sorted(json.dumps({k: v for k, v in r.items() if not k.startswith("wall")},
                                 sort_keys=True, default=str) for r in rows)

    assert len(dist) == 4 and table(dist) == table(serial)
    assert table(read_sweep_csv(tmp_path / "cluster.csv")) == table(
        read_sweep_csv(tmp_path / "serial.csv"))
    with pytest.raises(ValueError, match="^workers: a sweep on a cluster runs each diameter"):
        sweep(tmp_path / "other.csv", [600.0], [4.0], client=client, batch=False, **kw)


def test_bruteforce_grid_on_a_cluster_equals_the_serial_grid(client):
    from gearpd_jax.design.objective import DesignSpec
    from optimize._search import bruteforce

    spec = DesignSpec(excitation="sine", seeds=(0, 1), settle=0.002, duration=0.002,
                      config=_SPEC_CONFIG)
    base = {"fill": 0.6, "restitution": 0.7}
    serial = bruteforce(spec, base, [4.0, 5.0], progress=False)
    dist = bruteforce(spec, base, [4.0, 5.0], progress=False, client=client)
    for key in ("optimum_diameter_mm", "optimum_dissipated_per_cycle_J", "tied_with_optimum"):
        assert dist[key] == serial[key]
    drop = ("wall_s",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in dist["curve"]] == [
        {k: v for k, v in r.items() if k not in drop} for r in serial["curve"]]


def _same_estimate(a, b) -> None:
    import numpy as np

    assert a.value == b.value and a.value_stderr == b.value_stderr
    np.testing.assert_array_equal(a.grad, b.grad)
    np.testing.assert_array_equal(a.stderr, b.stderr)
    assert (a.settle_s, a.capped, a.n_particles, a.stencil) == (
        b.settle_s, b.capped, b.n_particles, b.stencil)


@pytest.mark.slow  # 35 s (run with -m slow)
def test_fd_stencils_on_a_cluster_equal_the_serial_stencils(client):
    """Each design of a stencil over operating points as one task: the serial estimate, bit for
    bit (damping-effect over two speeds: the batch path, the empty carrier's run on the
    workers; the one-point path is the search's, below)."""
    from gearpd_jax.design.estimators import estimate_gradient
    from gearpd_jax.design.goals import DesignProblem
    from gearpd_jax.design.objective import DesignSpec

    spec = DesignSpec(rpm=600.0, excitation="sine", seeds=(0, 1), settle=1.5e-3, duration=1e-3,
                      config={"hole_depth_mm": 10.0, "hole_diameter_mm": 10.0,
                              "sine_accel": 1000.0})
    x, vary = (4.0, 0.5, 0.7), ("restitution",)
    prob = DesignProblem(spec, "damping-effect", ((600.0, 4), (900.0, 4)))
    serial = estimate_gradient("fd", prob.spec, x, vary, problem=prob)
    dist = estimate_gradient("fd", prob.spec, x, vary, problem=prob, client=client)
    _same_estimate(dist, serial)
    assert dist.summary == serial.summary  # per-point values and stationarity too
    assert len(dist.summary["points"]) == 2
    with pytest.raises(ValueError, match="^client: the 'forward' estimator runs in this process"):
        estimate_gradient("forward", spec, x, ("diameter",), client=client)


def test_auto_settle_pilot_runs_as_a_task_and_the_search_is_the_serial_search(client):
    """The one-point dissipation with ``settle="auto"``: the pilot runs on a worker and gives the
    serial settle, each design and seed of a stencil is one task, and a two-iterate search on the
    cluster takes the serial search's iterates (values, gradients, s.e., settle)."""
    from gearpd_jax.design.objective import DesignSpec
    from optimize._search import search

    spec = DesignSpec(rpm=600.0, excitation="sine", seeds=(0, 1), settle="auto", duration=1e-3,
                      config={"hole_depth_mm": 10.0, "hole_diameter_mm": 10.0,
                              "sine_accel": 1000.0, "settle_max": 0.004})
    start = {"diameter": 4.0, "fill": 0.5, "restitution": 0.7}
    kw = dict(steps=2, learning_rate=0.3, progress=False)
    serial = search(spec, start, ("restitution",), **kw)
    dist = search(spec, start, ("restitution",), client=client, **kw)
    keep = ("design", "objective", "gradient", "stderr", "cost", "settle_s", "stencil")
    assert [{k: r.get(k) for k in keep} for r in dist.log] == [
        {k: r.get(k) for k in keep} for r in serial.log]
    assert (dist.design, dist.value, dist.stderr) == (serial.design, serial.value, serial.stderr)
    assert serial.log[0]["settle_s"] > 0


@pytest.mark.slow  # 35 s (run with -m slow)
def test_a_worker_killed_mid_case_costs_a_rerun_not_a_row(tmp_path, client):
    cfgs = [_BASE.replace(seed=s) for s in range(6)]
    out = tmp_path / "rows.jsonl"
    killed: list = []
    pids = client.run(os.getpid)

    def kill_one_busy_worker():
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not killed:
            busy = [w for w, tasks in client.processing().items() if tasks]
            done = len(out.read_text().splitlines()) if out.exists() else 0
            if busy and done >= 1:  # one case written, another one running: kill its worker
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(busy[0])
            time.sleep(0.05)

    watcher = threading.Thread(target=kill_one_busy_worker)
    watcher.start()
    rows = run_cases(cfgs, out=out, progress=False, client=client)
    watcher.join()
    assert killed, "no worker was killed: the test did not exercise the re-run"
    lines = out.read_text().splitlines()
    assert len(lines) == len(cfgs)  # every case once: none lost, none written twice
    assert sorted(json.loads(line)["seed"] for line in lines) == list(range(6))
    assert [r["config"]["seed"] for r in rows] == list(range(6))
    serial = run_cases(cfgs[:2], progress=False)  # a re-run case is the case
    assert [_physics(r) for r in rows[:2]] == [_physics(r) for r in serial]


def test_cluster_options_are_checked_before_anything_runs():
    for bad in (0, -2, True, 1.5):
        with pytest.raises(ValueError, match="^workers: expected a positive number"):
            cluster.check_options(workers=bad)
    with pytest.raises(ValueError, match="^workers: give workers .* not both"):
        cluster.check_options(workers=2, scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(ValueError, match="^scheduler: expected a scheduler address"):
        cluster.check_options(scheduler=" ")
    assert cluster.check_options() is False and cluster.check_options(workers=2) is True
    t0 = time.monotonic()
    with pytest.raises(ValueError, match="^--scheduler: cannot reach a Dask scheduler at "
                                         "'tcp://127.0.0.1:1'"):
        with cluster.connect(scheduler="tcp://127.0.0.1:1", scheduler_flag="--scheduler"):
            pass
    assert time.monotonic() - t0 < 5 * cluster.CONNECT_TIMEOUT_S  # fails in seconds, not minutes


def test_without_dask_the_options_say_how_to_get_it(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "distributed" else real(name, *a))
    with pytest.raises(ValueError, match=r"^--workers: needs dask.distributed.*\[cluster\]"):
        cluster.check_options(workers=2, workers_flag="--workers")
    assert cluster.check_options() is False  # the serial path needs nothing


def _slurm_example():
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "docs" / "examples" / "slurm_cluster.py"
    spec = importlib.util.spec_from_file_location("slurm_cluster", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_slurm_example_writes_the_job_script_it_is_asked_for(capsys):
    """docs/examples/slurm_cluster.py --dry-run: one job of N single-threaded workers with the
    partition, account, memory, wall time, environment and shared cache asked for."""
    ex = _slurm_example()
    assert ex.main(["--dry-run", "--jobs", "3", "--processes", "4", "--memory", "8GB",
                    "--walltime", "00:30:00", "--partition", "compute", "--account", "dem",
                    "--prologue", "source /opt/venv/bin/activate",
                    "--cache-dir", "/shared/xla"]) == 0
    script = capsys.readouterr().out
    for line in ("#SBATCH -p compute", "#SBATCH -A dem", "#SBATCH --cpus-per-task=4",
                 "#SBATCH --mem=8G", "#SBATCH -t 00:30:00", "source /opt/venv/bin/activate",
                 "export GEARPD_CACHE_DIR=/shared/xla"):
        assert line in script.splitlines(), line
    worker = next(ln for ln in script.splitlines() if "dask_worker" in ln)
    assert "--nthreads 1" in worker and "--nworkers 4" in worker
    for argv, msg in ((["--jobs", "0", "--", "cases"], "--jobs: expected a positive integer"),
                      (["--", "simulate"], "command: expected `-- cases|sweep|optimize"),
                      (["--", "cases", "--workers", "2"], "command: leave out --workers")):
        with pytest.raises(SystemExit):
            ex.main(argv)
        assert msg in capsys.readouterr().err


@pytest.mark.slow  # 40 s (run with -m slow)
def test_slurm_example_runs_cases_on_workers_the_queue_started(tmp_path, monkeypatch):
    """The example end to end on a stand-in queue: ``sbatch`` runs the job script in the
    background, ``scancel`` ends it; the cases run on those workers and the rows are the serial
    run's."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    # the queue keeps its own copy of the script (dask-jobqueue deletes its file on return)
    (bin_dir / "sbatch").write_text(
        f"#!/usr/bin/env bash\njob={tmp_path}/job.$$.sh\ncp \"$1\" \"$job\"\n"
        "setsid bash \"$job\" > \"$job.log\" 2>&1 < /dev/null &\n"
        "echo \"Submitted batch job $!\"\n")
    (bin_dir / "scancel").write_text("#!/usr/bin/env bash\nkill -TERM -- -\"$1\" 2>/dev/null || true\n")
    for f in ("sbatch", "scancel"):
        (bin_dir / f).chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    out = tmp_path / "rows.jsonl"
    grid = ["--diameters-mm", "5", "--seeds", "2", "--excitation", "sine", "--sine-freq", "1000",
            "--sine-accel", "500", "--hole-depth-mm", "10", "--settle", "0.002",
            "--duration", "0.002", "--no-progress"]
    ex = _slurm_example()
    assert ex.main(["--jobs", "1", "--processes", "2", "--memory", "4GB", "--wait-s", "120",
                    "--", "cases", *grid, "--out", str(out)]) == 0
    rows = read_cases(out)
    cfgs = [_BASE.replace(seed=s) for s in (0, 1)]
    serial = run_cases(cfgs, progress=False)
    assert sorted(_physics(r) for r in rows) == sorted(_physics(r) for r in serial)

