"""Run a gearpd multi-case command on a SLURM partition through dask-jobqueue.

    python docs/examples/slurm_cluster.py [SLURM options] -- cases --diameters-mm 1:9:1 \\
        --rpm 600 --seeds 8 --out study.jsonl
    python docs/examples/slurm_cluster.py --dry-run [SLURM options] -- …   # print the job script

Submits ``--jobs`` SLURM jobs, each running ``--processes`` single-threaded Dask worker
processes (one case at a time each), starts the scheduler in this process (run it on a login or
head node the compute nodes can reach), waits for the first worker, then runs the gearpd command
after ``--`` with ``--scheduler`` pointed at the scheduler. The command writes its output file
from this process only, as it does on one machine, so an interrupted study resumes by running
the same line again. The jobs are cancelled when the command ends.

Every worker needs gearpd-jax at the client's version (``--prologue 'source venv/bin/activate'``
activates an environment in the job script) and should share the compilation cache
(``GEARPD_CACHE_DIR`` on a shared file system, passed to the job with ``--cache-dir``).

Needs ``pip install -e '.[cluster]' dask-jobqueue`` on the node that runs this script.
"""

from __future__ import annotations

import argparse
import sys


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--jobs", type=int, default=2, help="SLURM jobs to submit (default 2)")
    p.add_argument("--processes", type=int, default=8,
                   help="worker processes per job, one core each (default 8)")
    p.add_argument("--memory", default="16GB",
                   help="memory per job (default 16GB; a case needs ≈ 1.2 GiB + 8 KiB per sphere)")
    p.add_argument("--walltime", default="02:00:00", help="per job, HH:MM:SS (default 2 h)")
    p.add_argument("--partition", default=None, help="SLURM partition (#SBATCH -p)")
    p.add_argument("--account", default=None, help="SLURM account (#SBATCH -A)")
    p.add_argument("--prologue", action="append", default=[],
                   help="a shell line run in the job before the workers start (repeatable)")
    p.add_argument("--cache-dir", default=None,
                   help="GEARPD_CACHE_DIR for the workers: a directory on a shared file system")
    p.add_argument("--interface", default=None,
                   help="network interface the scheduler and workers use (e.g. ib0)")
    p.add_argument("--wait-s", type=float, default=600.0,
                   help="how long to wait for the first worker to join, s (default 600)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the job script and exit without submitting anything")
    p.add_argument("command", nargs=argparse.REMAINDER,
                   help="after --: a gearpd subcommand and its options (cases, sweep, optimize)")
    return p


def check(a) -> list[str]:
    """The gearpd command after ``--``; ValueError naming the option on bad input."""
    for name in ("jobs", "processes"):
        v = getattr(a, name)
        if v < 1:
            raise ValueError(f"--{name}: expected a positive integer, got {v}")
    if a.wait_s <= 0:
        raise ValueError(f"--wait-s: expected a positive time in s, got {a.wait_s}")
    cmd = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not a.dry_run:
        if not cmd or cmd[0] not in ("cases", "sweep", "optimize"):
            raise ValueError("command: expected `-- cases|sweep|optimize [options]` after the "
                             f"SLURM options, got {' '.join(cmd) or 'nothing'}")
        if "--workers" in cmd or "--scheduler" in cmd:
            raise ValueError("command: leave out --workers / --scheduler; this script adds "
                             "--scheduler for the cluster it starts")
    return cmd


def make_cluster(a):
    from dask_jobqueue import SLURMCluster  # noqa: PLC0415 (not a dependency of the library)

    prologue = list(a.prologue)
    if a.cache_dir:
        prologue.append(f"export GEARPD_CACHE_DIR={a.cache_dir}")
    return SLURMCluster(cores=a.processes, processes=a.processes, memory=a.memory,
                        walltime=a.walltime, queue=a.partition, account=a.account,
                        interface=a.interface, job_script_prologue=prologue,
                        job_name="gearpd-worker",
                        # the scheduler's HTTP server on a free port of the head node
                        scheduler_options={"dashboard_address": ":0"})


def main(argv=None) -> int:
    p = parser()
    a = p.parse_args(argv)
    try:
        cmd = check(a)
    except ValueError as err:
        p.error(str(err))
    cluster = make_cluster(a)
    try:
        if a.dry_run:
            print(cluster.job_script())
            return 0
        from distributed import Client  # noqa: PLC0415

        from gearpd_jax.cli import main as gearpd  # noqa: PLC0415

        cluster.scale(jobs=a.jobs)
        print(f"slurm_cluster: scheduler at {cluster.scheduler_address}; {a.jobs} job(s) of "
              f"{a.processes} worker(s) submitted", file=sys.stderr)
        with Client(cluster) as client:
            client.wait_for_workers(1, timeout=a.wait_s)
        return gearpd([*cmd, "--scheduler", cluster.scheduler_address])
    finally:
        cluster.close()


if __name__ == "__main__":
    sys.exit(main())
