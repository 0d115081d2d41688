"""Many :func:`simulate` cases in one process, each summary appended to a JSON-lines file.

The notebooks' full settings and ``gearpd cases`` run grids of cases (diameters × speeds × load
classes × seeds) this way: cases that differ only in array values share the session's compiled
programs, a finished case is on disk at once, and a rerun with the same file resumes where the
last one stopped (a case is identified by its whole :class:`SimulationConfig`). One file per
process: two processes must not append to the same file.
"""

from __future__ import annotations

import glob
import json
import math
import os
import sys
import time

import numpy as np

from ._config import SimulationConfig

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
        cannot be placed) are left out. A file that does not exist contributes nothing.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    rows = []
    for pattern in paths:
        files = sorted(glob.glob(str(pattern))) or ([str(pattern)] if os.path.exists(pattern) else [])
        for f in files:
            rows += [r for r in _read_lines(f) if "skipped" not in r]
    return rows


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
    return (cfg.diameter_mm, cfg.fill, cfg.bed_fraction, cfg.hole_diameter_mm, cfg.hole_depth_mm,
            cfg.precision, cfg.seed)


def run_cases(configs, *, out=None, tags=None, history=None, progress: bool = True, log=None,
              share_settle: bool = False, **simulate_kw) -> list[dict]:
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
        **simulate_kw: passed to :func:`simulate` (``rebuild_every``, ``min_pairs_per_particle``, ...).

    Returns:
        One summary dict per case that ran, in the order of ``configs``, each with ``config``
        (the config as a dict) and ``tag``. A case whose random packing cannot place the bed
        (:func:`simulate` raises ``ValueError`` "fill: ...", e.g. ten 5 mm spheres in a 10 mm
        deep hole for some seeds) is reported, recorded as skipped in ``out`` and left out.

    Raises:
        ValueError: ``configs`` is not a sequence of configs, or ``tags`` has another length.
    """
    from ._simulate import simulate  # noqa: PLC0415

    configs = list(configs)
    for i, c in enumerate(configs):
        if not isinstance(c, SimulationConfig):
            raise ValueError(f"configs: item {i} is {type(c).__name__}, expected a SimulationConfig")
    if tags is not None:
        tags = list(tags)
        if len(tags) != len(configs):
            raise ValueError(f"tags: {len(tags)} tags for {len(configs)} configs")
    log = log or (lambda msg: print(f"gearpd: {msg}", file=sys.stderr))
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
    if out is not None and os.path.dirname(str(out)):
        os.makedirs(os.path.dirname(str(out)), exist_ok=True)
    rows, walls = [], []
    beds = {}  # bed_key -> (settled state, the case it came from)
    todo = sum(case_key(c) not in done for c in configs)
    for i, cfg in enumerate(configs):
        key = case_key(cfg)
        if key in done:
            row = done[key]
        else:
            t0 = time.perf_counter()
            bed = beds.get(bed_key(cfg)) if share_settle else None
            try:
                res = simulate(cfg, progress=progress, log=log,
                               start=None if bed is None else bed[0], **simulate_kw)
            except ValueError as e:
                if not str(e).startswith("fill:"):
                    raise
                row = {"config": cfg.to_dict(), "skipped": str(e)}
                log(f"skipped {_describe(cfg)}: {e}")
            else:
                row = dict(res.summary, config=cfg.to_dict(),
                           start="packing" if bed is None else bed[1])
                if share_settle and bed is None:
                    st = res.state
                    beds[bed_key(cfg)] = ({"pos": np.asarray(st.pos), "vel": np.asarray(st.vel),
                                           "angvel": np.asarray(st.angvel)}, _describe(cfg))
                if history is not None and history(cfg):
                    row["history"] = _history(res)
            if tags is not None:
                row["tag"] = tags[i]
            if out is not None:
                with open(out, "a") as fh:
                    fh.write(json.dumps(row, default=float) + "\n")
            walls.append(time.perf_counter() - t0)
            if progress:
                left = todo - len(walls)
                eta = f", about {math.ceil(left * np.mean(walls) / 60)} min left" if left else ""
                log(f"case {len(walls)}/{todo} ({_describe(cfg)}) in {walls[-1]:.0f} s{eta}")
        if "skipped" not in row:
            rows.append(row)
    return rows


def _describe(cfg) -> str:
    s = f"{cfg.diameter_mm:g} mm, {cfg.rpm:g} rpm"
    if cfg.excitation == "gear":
        s += f", load class {cfg.load_class}"
    return s + f", seed {cfg.seed}"
