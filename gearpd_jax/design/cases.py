"""Many :func:`simulate` cases in one process, each summary appended to a JSON-lines file.

The notebooks' full settings and ``gearpd cases`` run grids of cases (diameters × speeds × load
classes × seeds) this way: cases that differ only in array values share the session's compiled
programs, a finished case is on disk at once, and a rerun with the same file resumes where the
last one stopped (a case is identified by its whole :class:`SimulationConfig`). A file has one
writer at a time: a second process asking for it is refused (:func:`exclusive_writer`).
"""

from __future__ import annotations

import contextlib
import glob
import json
import math
import os
import sys
import time
import warnings

import numpy as np

from gearpd_jax.config import SimulationConfig

# Columns of ``SimulationResult.records`` kept as a row's ``history`` (Fig. 16 from files).
HISTORY_COLUMNS = ("t", "dissip_normal", "dissip_tangential", "dissip_rolling")


def case_key(cfg: SimulationConfig) -> str:
    """The identity of a case in a rows file: its whole config as canonical JSON."""
    return json.dumps(cfg.to_dict(), sort_keys=True, default=float)


def read_cases(paths) -> list[dict]:
    """The rows that :func:`run_cases` wrote, in file order.

    Args:
        paths: a path, a glob pattern (``"runs/*.jsonl"``) or a list of them; a file that
            holds one JSON list of summaries is read as such.

    Returns:
        The summaries of the cases that ran (each with ``config``, the case's config as a dict,
        ``tag`` when one was given and ``history`` when kept); skipped cases (a packing that
        cannot be placed) are left out. A file that does not exist contributes nothing. A case
        that appears twice (same config and tag) is kept once, with a ``UserWarning``.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    rows, seen, dropped = [], set(), 0
    for pattern in paths:
        files = sorted(glob.glob(str(pattern))) or ([str(pattern)] if os.path.exists(pattern) else [])
        for f in files:
            for r in _read_lines(f):
                if "skipped" in r:
                    continue
                key = _row_key(r)
                if key in seen:
                    dropped += 1
                    continue
                seen.add(key)
                rows.append(r)
    if dropped:
        warnings.warn(f"read_cases: {dropped} duplicate row(s) dropped (the same case written "
                      "twice, e.g. by two runs on one file); the first of each is kept",
                      UserWarning, stacklevel=2)
    return rows


def _row_key(row: dict) -> str:
    """A row's case: its config and tag (rows without a config: the whole row)."""
    if "config" in row:
        return json.dumps([row["config"], row.get("tag")], sort_keys=True, default=float)
    return json.dumps(row, sort_keys=True, default=float)


def _read_lines(path) -> list[dict]:
    out = []
    with open(path) as fh:
        if fh.read(1) == "[":  # a JSON list of summaries (the notebooks' files before run_cases)
            fh.seek(0)
            return json.load(fh)
        fh.seek(0)
        for n, line in enumerate(fh, 1):
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                # a run killed mid-write leaves a partial last line: that case reruns
                print(f"gearpd: {path}:{n}: unreadable line ignored (an interrupted write?)",
                      file=sys.stderr)
    return out


def _history(res) -> dict:
    return {k: np.asarray(res.records[k]).tolist() for k in HISTORY_COLUMNS}


def bed_key(cfg: SimulationConfig) -> tuple:
    """What identifies a bed that cases may share (:func:`run_cases` with ``share_settle``): the
    particle count and size, the hole, the precision and the seed. Speed, load class, excitation,
    materials, friction, restitution, contact law and carrier are not in it: a settled bed of
    the same spheres in the same hole is a valid start under any of them, and each case's own
    settle re-equilibrates it. The seed is, so an ensemble over seeds stays an ensemble of
    independent packings."""
    return (cfg.diameter_mm, cfg.diameter2_mm if cfg.mixed else None, cfg.mix, cfg.fill,
            cfg.bed_fraction, cfg.hole_diameter_mm, cfg.hole_depth_mm, cfg.precision, cfg.seed)


def run_cases(configs, *, out=None, tags=None, history=None, progress: bool = True, log=None,
              share_settle: bool = False, target_stderr: float | None = None,
              max_seeds: int = 32, workers: int | None = None, scheduler: str | None = None,
              client=None, **simulate_kw) -> list[dict]:
    """Run :func:`simulate` for each config; return (and append to ``out``) one row per case.

    Args:
        configs: :class:`SimulationConfig` objects (all validated before the first run).
        out: JSON-lines file. Each finished case is appended as one line at once; cases already
            in the file (same config) are not run again but returned from it. None: no file.
        tags: optional labels, one per config, stored as the row's ``tag``.
        history: None, or a callable ``config -> bool``: keep that case's cumulative
            dissipation per pair-list block (``t`` in s, ``dissip_*`` in J; what
            :func:`plot_dissipation_history` draws) as the row's ``history``.
        progress: each case's progress bar and, after each case, a line with the cases done and
            a rough time left (the mean wall time per case so far; cases differ in cost).
        share_settle: the first case run of each bed (:func:`bed_key`) settles from its random
            packing; the bed's later cases start from that case's final, settled state (its
            positions, velocities and spins; ``simulate(start=...)``) and settle again by their
            own ``settle`` (``"auto"``: until stationary, from a settled bed usually the minimum
            of ``settle_window`` cycles). The row's ``start`` says which: ``"packing"`` or the
            case it started from. A resumed run has no state of the cases already in the file,
            so its first new case of a bed settles from the packing.
        log: callable for messages (default: print to stderr).
        target_stderr: None, or a relative standard error (e.g. 0.1): after the given configs
            ran, each ensemble (the configs that differ only in ``seed``, see
            :func:`ensemble_stats`) whose standard error of the mean dissipation per cycle is
            above ``target_stderr`` × its mean gets more seeds (the next unused ones, as many as
            1/√n scaling says it needs), round after round, until every ensemble meets the
            target or has tried ``max_seeds`` seeds. Beds of few large spheres under strong
            shaking are bistable, and their ensembles need many more members than others.
        max_seeds: the most seeds an ensemble tries with ``target_stderr`` (skipped packings
            count).
        workers: run the cases on an embedded Dask ``LocalCluster`` of this many
            single-threaded worker processes (:mod:`gearpd_jax.cluster`; needs the ``cluster``
            extra). One case is one task (one bed's cases with ``share_settle``); this process
            alone writes ``out``, each row as its case finishes, so rows are in the order the
            cases finish, the returned list in the order of ``configs``; the rows are the serial
            run's (same seeds, same programs). None (default): one case after another here.
        scheduler: the address of an existing Dask scheduler (``tcp://host:8786``) instead.
        client: a connected ``distributed.Client`` (e.g. from :func:`gearpd_jax.cluster.connect`)
            to run on instead of ``workers`` / ``scheduler``; left open.
        **simulate_kw: passed to :func:`simulate` (``rebuild_every``, ``min_pairs_per_particle``, ...).

    Returns:
        One summary dict per case that ran, in the order of ``configs``, each with ``config``
        (the config as a dict) and ``tag``. A case whose random packing cannot place the bed
        (:func:`simulate` raises ``ValueError`` "fill: ...", e.g. ten 5 mm spheres in a 10 mm
        deep hole for some seeds) is reported, recorded as skipped in ``out`` and left out.

    Raises:
        ValueError: ``configs`` is not a sequence of configs, or ``tags`` has another length.
    """
    configs = list(configs)
    for i, c in enumerate(configs):
        if not isinstance(c, SimulationConfig):
            raise ValueError(f"configs: item {i} is {type(c).__name__}, expected a SimulationConfig")
    if tags is not None:
        tags = list(tags)
        if len(tags) != len(configs):
            raise ValueError(f"tags: {len(tags)} tags for {len(configs)} configs")
    if target_stderr is not None and not (math.isfinite(target_stderr) and target_stderr > 0):
        raise ValueError(f"target_stderr: expected a positive relative standard error, got "
                         f"{target_stderr!r}")
    if not (isinstance(max_seeds, int) and max_seeds >= 1):
        raise ValueError(f"max_seeds: expected a positive integer, got {max_seeds!r}")
    from gearpd_jax import cluster as _cluster  # noqa: PLC0415

    _cluster.check_options(workers, scheduler)
    log = log or (lambda msg: print(f"gearpd: {msg}", file=sys.stderr))
    with contextlib.ExitStack() as stack:
        if out is not None:
            from gearpd_jax.outputs import check_out_file, exclusive_writer  # noqa: PLC0415

            if os.path.dirname(str(out)):
                os.makedirs(os.path.dirname(str(out)), exist_ok=True)
            check_out_file(out, "cases", flag="out")
            stack.enter_context(exclusive_writer(out, "out"))
        client = stack.enter_context(_cluster.connect(workers, scheduler, client=client))

        def run(cs, ts):
            return _run(cs, out, ts, history, progress, log, share_settle, simulate_kw, client)

        return _until_target(run, configs, tags, target_stderr, max_seeds, log)


def _value(row) -> float:
    """The ensemble quantity of a row: dissipation per mesh cycle (J), or in the window (J)."""
    v = row.get("dissipated_per_cycle_J")
    return float(v if v is not None else row["dissipated_J"]["total"])


def _ensemble_key(config: dict, tag) -> str:
    return json.dumps([{k: v for k, v in config.items() if k != "seed"}, tag], sort_keys=True,
                      default=float)


def ensemble_stats(rows, target_stderr: float | None = None) -> list[dict]:
    """The ensembles in ``rows``: rows whose configs (and tags) differ only in ``seed``.

    A row's config is read as resuming reads it: a field the row lacks (it was written before
    the field existed) takes its default, so its seeds and a later run's make one ensemble.

    Returns one dict per ensemble, in the order first seen: ``config`` (without ``seed``),
    ``tag``, ``seeds`` (sorted), ``n``, ``mean`` and ``stderr`` of the dissipation per mesh cycle
    (J; the window's total for a gear at rest), ``rel_stderr`` (stderr / |mean|, inf for fewer
    than two members or a zero mean) and, with ``target_stderr``, ``converged``.
    """
    groups: dict = {}
    for r in rows:
        if "config" not in r:
            continue
        config = SimulationConfig.from_dict(r["config"]).to_dict()
        g = groups.setdefault(_ensemble_key(config, r.get("tag")),
                              {"config": {k: v for k, v in config.items() if k != "seed"},
                               "tag": r.get("tag"), "seeds": [], "values": []})
        g["seeds"].append(int(config.get("seed", 0)))
        g["values"].append(_value(r))
    out = []
    for g in groups.values():
        v = np.asarray(g.pop("values"))
        mean = float(v.mean())
        se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.inf
        rel = se / abs(mean) if mean != 0 and math.isfinite(se) else math.inf
        g.update(seeds=sorted(g["seeds"]), n=int(v.size), mean=mean, stderr=se, rel_stderr=rel)
        if target_stderr is not None:
            g["converged"] = rel <= target_stderr
        out.append(g)
    return out


def _until_target(run, configs, tags, target, max_seeds, log) -> list[dict]:
    """``run(configs, tags)``, then (with a ``target`` relative s.e.) more seeds per ensemble."""
    rows = run(configs, tags)
    if target is None:
        return rows
    tags = tags if tags is not None else [None] * len(configs)
    tried: dict = {}  # ensemble -> (a config of it, its tag, the seeds tried)
    for c, t in zip(configs, tags):
        k = _ensemble_key(c.to_dict(), t)
        tried.setdefault(k, (c, t, set()))[2].add(c.seed)
    while True:
        stats = {_ensemble_key(dict(g["config"], seed=0), g["tag"]): g
                 for g in ensemble_stats(rows)}
        more, more_tags, cases = [], [], 0
        for k, (c, t, seeds) in tried.items():
            g = stats.get(k)
            n = g["n"] if g else 0
            rel = g["rel_stderr"] if g else math.inf
            if rel <= target or len(seeds) >= max_seeds:
                continue
            # s.e. ∝ 1/√n: the members the target needs, at least one more, within max_seeds
            need = math.ceil(n * (rel / target) ** 2) - n if math.isfinite(rel) else max(2 - n, 1)
            add = min(max(1, need), max_seeds - len(seeds))
            new = [s for s in range(max(seeds) + 1, max(seeds) + 1 + add)]
            seeds.update(new)
            cases += 1
            more += [c.replace(seed=s) for s in new]
            more_tags += [t] * len(new)
        if not more:
            break
        log(f"target s.e. {100 * target:g} %: {len(more)} more seed(s) for {cases} case(s)")
        rows = rows + run(more, more_tags if any(t is not None for t in more_tags) else None)
    for g in ensemble_stats(rows, target):
        if not g["converged"]:
            log(f"{_describe_case(SimulationConfig.from_dict(dict(g['config'], seed=0)))}: "
                f"s.e. {100 * g['rel_stderr']:.3g} % of the mean after {g['n']} seed(s), above "
                f"the target {100 * target:g} % (max_seeds {max_seeds} reached)")
    return rows


def _run(configs, out, tags, history, progress, log, share_settle, simulate_kw,
         client=None) -> list[dict]:
    done = {}
    if out is not None and os.path.exists(out):
        for r in _read_lines(out):
            if "config" in r:
                done[case_key(SimulationConfig.from_dict(r["config"]))] = r
        if done:
            log(f"{out}: {len(done)} case(s) already there, resuming")
        with open(out, "rb+") as fh:  # a killed write leaves no newline: start the next row afresh
            if fh.seek(0, os.SEEK_END) > 0:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":
                    fh.write(b"\n")
    new: dict = {}  # index -> row of a case run now

    def finish(i, row):
        if tags is not None:
            row["tag"] = tags[i]
        if out is not None:
            with open(out, "a") as fh:
                fh.write(json.dumps(row, default=float) + "\n")
        new[i] = row

    todo = [i for i, c in enumerate(configs) if case_key(c) not in done]
    if client is None:
        walls: list = []
        beds: dict = {}  # bed_key -> (settled state, the case it came from)
        for i in todo:
            t0 = time.perf_counter()
            finish(i, _case_row(configs[i], beds if share_settle else None,
                                history is not None and history(configs[i]), progress, log,
                                simulate_kw))
            walls.append(time.perf_counter() - t0)
            if progress:
                left = len(todo) - len(walls)
                eta = f", about {math.ceil(left * np.mean(walls) / 60)} min left" if left else ""
                log(f"case {len(walls)}/{len(todo)} ({_describe(configs[i])}) in "
                    f"{walls[-1]:.0f} s{eta}")
    else:
        _run_on_cluster(client, configs, todo, history, progress, log, share_settle,
                        simulate_kw, finish)
    rows = []
    for i, cfg in enumerate(configs):
        row = new[i] if i in new else done[case_key(cfg)]
        if "skipped" not in row:
            rows.append(row)
    return rows


def _case_row(cfg, beds, keep_history, progress, log, simulate_kw) -> dict:
    """One case's row: its summary and config, or ``skipped`` when its packing cannot be
    placed. ``beds``: the settled beds to start from and to add to (``share_settle``), or None."""
    from gearpd_jax.simulation import simulate  # noqa: PLC0415

    bed = beds.get(bed_key(cfg)) if beds is not None else None
    try:
        res = simulate(cfg, progress=progress, log=log,
                       start=None if bed is None else bed[0], **simulate_kw)
    except ValueError as e:
        if not str(e).startswith("fill:"):
            raise
        log(f"skipped {_describe(cfg)}: {e}")
        return {"config": cfg.to_dict(), "skipped": str(e)}
    row = dict(res.summary, config=cfg.to_dict(), start="packing" if bed is None else bed[1])
    if beds is not None and bed is None:
        st = res.state
        beds[bed_key(cfg)] = ({"pos": np.asarray(st.pos), "vel": np.asarray(st.vel),
                               "angvel": np.asarray(st.angvel)}, _describe(cfg))
    if keep_history:
        row["history"] = _history(res)
    return row


def _cluster_task(group, *, x64, share_settle, simulate_kw):
    """A worker's task: the cases of ``group`` (``(index, config dict, keep history)``; one
    case, or one bed's cases with ``share_settle``), each as :func:`_case_row` gives it, with
    the messages it logged."""
    from gearpd_jax.cluster import worker_setup  # noqa: PLC0415

    worker_setup(x64)
    beds: dict | None = {} if share_settle else None
    out = []
    for i, cfg, keep in group:
        msgs: list = []
        row = _case_row(SimulationConfig.from_dict(cfg), beds, keep, False, msgs.append,
                        simulate_kw)
        out.append((i, row, msgs))
    return out


def _run_on_cluster(client, configs, todo, history, progress, log, share_settle, simulate_kw,
                    finish) -> None:
    """The ``todo`` cases on the cluster, one task per case (per bed with ``share_settle``:
    its cases start from its first one's settled state, so they run in order on one worker);
    each finished row is handed to ``finish`` in this process, which writes it."""
    import jax  # noqa: PLC0415

    from gearpd_jax.cluster import as_completed  # noqa: PLC0415

    groups: dict = {}
    for i in todo:
        key = bed_key(configs[i]) if share_settle else i
        groups.setdefault(key, []).append(
            (i, configs[i].to_dict(), history is not None and history(configs[i])))
    bar = None
    if progress:
        from tqdm.auto import tqdm  # noqa: PLC0415

        bar = tqdm(total=len(todo), desc="cases", unit="case")
    try:
        for _, results in as_completed(client, _cluster_task, list(groups.values()),
                                       x64=bool(jax.config.read("jax_enable_x64")),
                                       share_settle=share_settle, simulate_kw=simulate_kw):
            for i, row, msgs in results:
                for m in msgs:
                    log(f"{_describe(configs[i])}: {m}")
                finish(i, row)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(_describe(configs[i]))
    finally:
        if bar is not None:
            bar.close()


def _describe_case(cfg) -> str:
    s = f"{cfg.diameter_mm:g} mm, {cfg.rpm:g} rpm"
    return s + (f", load class {cfg.load_class}" if cfg.excitation == "gear" else "")


def _describe(cfg) -> str:
    return f"{_describe_case(cfg)}, seed {cfg.seed}"
