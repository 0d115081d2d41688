"""Resumable speed × diameter sweeps of the design objective (``gearpd sweep``).

Every case (rpm, diameter, fill) is the ensemble objective of :mod:`gearpd_jax.design.objective` (the same
relaxed model as the design search, ``vmap`` over seeds and holes).

Batched (default): for each diameter, the missing speeds are evaluated together by
:func:`gearpd_jax.design.batch.evaluate_speeds` — one compiled program for speeds × seeds × holes,
sharded over the devices JAX sees — and their rows are appended (and fsync-ed) when that batch
finishes. The speeds of a diameter share one time step and pair-list cadence, chosen from *all*
the sweep's speeds (:func:`gearpd_jax.design.batch.speed_settings`: the highest speed's), so a row does
not depend on which speeds were still missing when it was computed (``dt_s`` records it).
``batch=False`` evaluates case by case with each speed's own default dt (one row per case).

A rerun with the same ``--out`` reads the finished rows and computes only the missing cases, so
an interrupted sweep loses at most the batch in flight. A count the packing generator cannot
place (e.g. ψ = 0.6 of 6–9 mm spheres in a 15 mm hole) is capped at the count it can place:
``n_particles`` is the capped count, ``n_requested`` what ψ asked for, ``status = capped: …``. A
case that cannot be evaluated at all is written with NaN energies and ``status = infeasible: …``
(and not retried).

No silent loss: a batch whose run health flags trip (pair-list overflow, skin violation or
non-finite energies in any member) is re-run once with twice the pair head-room and half the
pair-list cadence; if it trips again its rows are written with ``status = failed: …`` and the
sweep goes on with the next diameter (a rerun of the sweep retries them).
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import sys
import time
from typing import Any

from gearpd_jax.design.batch import evaluate_speeds, prepare_speeds, speed_settings
from gearpd_jax.design.objective import (
    RERUN_EXTRA_CAPACITY,
    DesignSpec,
    evaluate_design,
    rerun_cadence,
    validate_design,
)
from gearpd_jax.design.tables import COLUMNS, MODEL_DEFAULTS, _key


def read_done(path) -> set:
    """Keys of the finished cases in an existing CSV (an unfinished last line is ignored)."""
    if not os.path.exists(path):
        return set()
    done = set()
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            try:
                float(row["dissipated_J"])
                if str(row.get("status", "")).startswith("failed"):
                    continue  # health flags tripped twice: a rerun tries again
                done.add(_key(row))
            except (KeyError, TypeError, ValueError):
                continue
    return done


def _status(ev) -> str:
    if getattr(ev, "capped", False):
        return (f"capped: {ev.n_requested:.3g} particles requested, {ev.n_particles:.0f} placed "
                "(the packing generator's limit)")
    return "ok"


def _result_row(row, ev, k=None, wall=0.0, dt=""):
    """A finished row from an Evaluation (``k`` None) or speed ``k`` of a SpeedEvaluation."""
    if k is not None:
        ev_k = ev.evaluation(k)
        dt = ev.dt
    else:
        ev_k = ev
    return dict(row, dissipated_J=ev_k.dissipated_J, dissipated_per_cycle_J=ev_k.dissipated_per_cycle_J,
                stderr_per_cycle_J=ev_k.stderr_per_cycle_J, n_particles=ev_k.n_particles,
                n_slots=ev_k.n_slots, wall_time_s=wall, status=_status(ev_k),
                n_requested=getattr(ev_k, "n_requested", ""), dt_s=dt,
                settle_used_s=getattr(ev_k, "settle_s", ""), steady=getattr(ev_k, "steady", ""))


def _failed_row(row, e, wall, kind="infeasible"):
    return dict(row, dissipated_J="nan", dissipated_per_cycle_J="nan", stderr_per_cycle_J="nan",
                n_particles="", n_slots="", wall_time_s=wall, status=f"{kind}: {e}",
                n_requested="", dt_s="")


def _header(path):
    """The existing file's columns (a file from before a column was added keeps its own)."""
    if not os.path.exists(path) or os.path.getsize(path) == 0:
        return None
    with open(path, newline="") as fh:
        first = fh.readline()
    return next(csv.reader([first])) if first.strip() else None


def sweep(out_path, rpms, diameters_mm, *, fill=0.6, restitution=0.7, load_class=4,
          excitation="sine", holes=1, seeds=2, settle="auto", duration=0.01, config=None,
          progress=True, log=None, batch=True, devices=None, target_stderr=None,
          max_seeds=32, workers=None, scheduler=None, client=None) -> list[dict]:
    """Run the missing cases of ``rpms × diameters_mm`` and append them to ``out_path``.

    ``settle``: ``"auto"`` (each diameter's batch settles as long as the longest pilot over the
    sweep's speeds asks, :func:`gearpd_jax.design.objective.pilot_settle`; the row's ``settle_used_s``)
    or a time in s;
    ``batch``: evaluate each diameter's missing speeds as one batch (see the module text);
    ``devices``: the devices the batch is sharded over (None: all);
    ``target_stderr``: None, or a relative standard error: a case whose ``stderr_per_cycle_J`` is
    above ``target_stderr`` × its mean is evaluated again with more seeds (0 … n−1 with n from
    1/√n scaling, at most ``max_seeds``; a new row, the ensemble re-run whole) until it meets
    the target or has ``max_seeds`` (:func:`final_rows` keeps each case's largest ensemble);
    ``workers`` / ``scheduler`` / ``client``: run each diameter's batch as one task on a Dask
    cluster (as :func:`gearpd_jax.design.cases.run_cases`; this process writes the rows, a
    batch's as it ends, so a rerun resumes as before; the rows are the serial sweep's).
    Returns the rows computed in this call. Raises ``ValueError`` naming the argument on bad
    input (before anything is compiled)."""
    rpms = [float(r) for r in rpms]
    diameters_mm = [float(d) for d in diameters_mm]
    if not rpms:
        raise ValueError("rpm: no speed given")
    if not diameters_mm:
        raise ValueError("diameters_mm: no diameter given")
    for r in rpms:
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"rpm: speeds must be positive, got {r}")
    for d in diameters_mm:
        try:
            validate_design(d, fill, restitution)
        except ValueError as e:  # name the sweep's argument: diameters_mm, fill or restitution
            name, _, rest = str(e).partition(":")
            raise ValueError(f"{'diameters_mm' if name == 'diameter' else name}:{rest}") from None
    if not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"seeds: expected a positive integer, got {seeds!r}")
    if target_stderr is not None and not (math.isfinite(target_stderr) and target_stderr > 0):
        raise ValueError(f"target_stderr: expected a positive relative standard error, got "
                         f"{target_stderr!r}")
    if not (isinstance(max_seeds, int) and max_seeds >= seeds):
        raise ValueError(f"max_seeds: expected an integer ≥ seeds ({seeds}), got {max_seeds!r}")

    def specs(n):
        return {r: DesignSpec(rpm=r, load_class=load_class, excitation=excitation, holes=holes,
                              seeds=tuple(range(n)), settle=settle, duration=duration,
                              config=dict(config or {})) for r in rpms}

    from gearpd_jax import cluster as _cluster  # noqa: PLC0415
    from gearpd_jax.outputs import check_out_file, exclusive_writer  # noqa: PLC0415

    distributed = _cluster.check_options(workers, scheduler) or client is not None
    if distributed and (not batch or devices is not None):
        raise ValueError("workers: a sweep on a cluster runs each diameter's batch on one "
                         "worker's own devices (batch=True, devices=None)")
    check_out_file(out_path, "sweep", flag="out_path")
    log = log or (lambda m: print(f"gearpd: {m}", file=sys.stderr))
    with contextlib.ExitStack() as stack:
        stack.enter_context(exclusive_writer(out_path, "out_path"))
        client = stack.enter_context(_cluster.connect(workers, scheduler, client=client))
        return _sweep_to_target(out_path, rpms, diameters_mm, fill, restitution, load_class,
                                excitation, holes, seeds, settle, duration, specs, progress, log,
                                batch, devices, client, target_stderr, max_seeds)


def _sweep_to_target(out_path, rpms, diameters_mm, fill, restitution, load_class, excitation,
                     holes, seeds, settle, duration, specs, progress, log, batch, devices, client,
                     target_stderr, max_seeds) -> list[dict]:
    rows = _sweep(out_path, rpms, diameters_mm, fill, restitution, load_class, excitation,
                  holes, seeds, settle, duration, specs(seeds), progress, log, batch, devices,
                  client)
    if target_stderr is None:
        return rows
    mine = {(round(r, 9), round(d, 9)) for r in rpms for d in diameters_mm}
    while True:
        from gearpd_jax.design.tables import read_sweep_csv  # noqa: PLC0415

        todo: dict = {}  # seeds -> {diameter: [rpm]}
        for row in final_rows(read_sweep_csv(out_path)):
            if (round(row["rpm"], 9), round(row["diameter_mm"], 9)) not in mine or not (
                    row["fill"] == fill and row["restitution"] == restitution
                    and int(row["load_class"]) == load_class):
                continue
            n = int(row["seeds"])
            mean, se = row.get("dissipated_per_cycle_J"), row.get("stderr_per_cycle_J")
            if mean is None or se is None or not math.isfinite(mean) or n >= max_seeds:
                continue
            rel = se / abs(mean) if mean else math.inf
            if rel <= target_stderr:
                continue
            need = math.ceil(n * (rel / target_stderr) ** 2) if math.isfinite(rel) else 2 * n
            n2 = min(max_seeds, max(n + 1, need))
            todo.setdefault(n2, {}).setdefault(row["diameter_mm"], []).append(row["rpm"])
        if not todo:
            return rows
        for n2, by_d in todo.items():
            for d, rs in by_d.items():
                log(f"d={d:g} mm at {', '.join(f'{r:g}' for r in rs)} rpm: s.e. above "
                    f"{100 * target_stderr:g} % of the mean; re-running with {n2} seeds")
                rows += _sweep(out_path, rs, [d], fill, restitution, load_class, excitation,
                               holes, n2, settle, duration, specs(n2), progress, log, batch,
                               devices, client)


def final_rows(rows) -> list[dict]:
    """Each case's row with the largest ensemble: of rows that differ only in ``seeds`` (a case
    re-run with more seeds by ``target_stderr``), the one with the most, in file order."""
    best: dict = {}
    for row in rows:
        try:
            key = _key(dict(row, seeds=0))
        except (KeyError, TypeError, ValueError):
            continue
        if key not in best or float(row["seeds"]) > float(best[key]["seeds"]):
            best[key] = row
    keep = {id(r) for r in best.values()}
    return [r for r in rows if id(r) in keep]


def _sweep(out_path, rpms, diameters_mm, fill, restitution, load_class, excitation, holes, seeds,
           settle, duration, specs, progress, log, batch, devices, client=None) -> list[dict]:
    done = read_done(out_path)
    base = next(iter(specs.values())).config if specs else {}
    model = {k: base.get(k, v) for k, v in MODEL_DEFAULTS.items()}
    header = _header(out_path)
    for k, v in model.items():
        if header is not None and k not in header and v != MODEL_DEFAULTS[k]:
            raise ValueError(f"out_path: {out_path} has no {k!r} column (its rows are {k} "
                             f"{MODEL_DEFAULTS[k]!r}); write {k} {v!r} to a new file")
    cases = []
    for d in diameters_mm:
        for r in rpms:
            row = {"rpm": r, "diameter_mm": d, "fill": fill, "restitution": restitution, "load_class": load_class,
                   "excitation": excitation, "holes": holes, "seeds": seeds, "settle_s": settle,
                   "duration_s": duration, **model}
            if _key(row) not in done:
                cases.append(row)
    log = log or (lambda m: print(f"gearpd: {m}", file=sys.stderr))
    if len(done):
        log(f"resuming {out_path}: {len(done)} finished case(s), {len(cases)} to run")
    bar = None
    if progress and cases:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cases), desc="sweep", unit="case", file=sys.stderr, leave=False)
    rows = []
    with open(out_path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=header or COLUMNS, extrasaction="ignore")
        if header is None:
            w.writeheader()
            fh.flush()

        def emit(done_rows):
            for row in done_rows:
                w.writerow(row)
            fh.flush()
            os.fsync(fh.fileno())
            rows.extend(done_rows)
            if bar is not None:
                bar.update(len(done_rows))

        if batch and client is not None:
            _batches_on_cluster(client, [(d, [row for row in cases if row["diameter_mm"] == d])
                                         for d in diameters_mm], specs, rpms, fill, restitution,
                                log, emit, bar)
        elif batch:
            for d in diameters_mm:
                todo = [row for row in cases if row["diameter_mm"] == d]
                if not todo:
                    continue
                if bar is not None:
                    bar.set_postfix(d=f"{d:g} mm", speeds=len(todo))
                emit(_batch_rows(d, todo, specs, rpms, fill, restitution, devices, log))
        else:
            for row in cases:
                t0 = time.perf_counter()
                try:
                    ev = evaluate_design(specs[row["rpm"]], row["diameter_mm"], fill, restitution)
                except ValueError as e:
                    log(f"case rpm={row['rpm']:g}, d={row['diameter_mm']:g} mm skipped: {e}")
                    emit([_failed_row(row, e, time.perf_counter() - t0)])
                else:
                    emit([_result_row(row, ev, wall=time.perf_counter() - t0)])
    if bar is not None:
        bar.close()
    return rows


def _batch_rows(d, todo, specs, rpms, fill, restitution, devices, log) -> list[dict]:
    """The rows of one diameter's missing speeds ``todo``, evaluated as one batch (with the
    documented re-run on a tripped health flag; failed or infeasible rows say so)."""
    t0 = time.perf_counter()
    spec = specs[todo[0]["rpm"]]
    speeds = [row["rpm"] for row in todo]
    try:
        settings = speed_settings(spec, rpms, (d, fill, restitution))
        try:
            ev: Any = evaluate_speeds(spec, speeds, d, fill, restitution, settings=settings,
                                      devices=devices)
        except FloatingPointError as e:  # documented re-run, then give up loudly
            log(f"d={d:g} mm: {e}; re-running with 2x pair head-room and half the cadence")
            retry = dict(settings, rebuild_every=rerun_cadence(settings["rebuild_every"]))
            sb = prepare_speeds(spec, speeds, [(d, fill, restitution)], settings=retry,
                                extra_capacity=RERUN_EXTRA_CAPACITY)
            ev = evaluate_speeds(spec, speeds, d, fill, restitution, settings=retry,
                                 devices=devices, batch=sb)
    except ValueError as e:  # the design cannot be set up (e.g. no sphere fits)
        log(f"d={d:g} mm skipped: {e}")
        return [_failed_row(row, e, time.perf_counter() - t0) for row in todo]
    except FloatingPointError as e:
        log(f"d={d:g} mm failed after the re-run: {e}")
        return [_failed_row(row, e, time.perf_counter() - t0, "failed") for row in todo]
    wall = (time.perf_counter() - t0) / len(todo)
    return [_result_row(row, ev, k, wall) for k, row in enumerate(todo)]


def _batch_task(item, *, x64, specs, rpms, fill, restitution):
    """A worker's task: one diameter's batch (:func:`_batch_rows` on the worker's own
    devices), with the messages it logged."""
    from gearpd_jax.cluster import worker_setup  # noqa: PLC0415

    worker_setup(x64)
    d, todo = item
    msgs: list = []
    return _batch_rows(d, todo, specs, rpms, fill, restitution, None, msgs.append), msgs


def _batches_on_cluster(client, items, specs, rpms, fill, restitution, log, emit, bar) -> None:
    """Each diameter's batch as one task; this process writes each batch's rows as it ends."""
    import jax  # noqa: PLC0415

    from gearpd_jax.cluster import as_completed  # noqa: PLC0415

    items = [(d, todo) for d, todo in items if todo]
    for i, (rows, msgs) in as_completed(client, _batch_task, items,
                                        x64=bool(jax.config.read("jax_enable_x64")),
                                        specs=specs, rpms=rpms, fill=fill,
                                        restitution=restitution):
        for m in msgs:
            log(m)
        if bar is not None:
            bar.set_postfix(d=f"{items[i][0]:g} mm", speeds=len(rows))
        emit(rows)
