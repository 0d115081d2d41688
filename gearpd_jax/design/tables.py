"""Tables of results: ensemble statistics of result rows, ``gearpd sweep`` CSV files and the best
diameter of a sweep with its statistical tie (numpy only; the figures in :mod:`gearpd_jax.plot`
draw from these)."""

from __future__ import annotations

import math

import numpy as np

#: The ``gearpd sweep`` CSV: its columns, and the ones that identify a case.
COLUMNS = ("rpm", "diameter_mm", "fill", "restitution", "load_class", "excitation", "holes",
           "seeds", "settle_s", "duration_s", "dissipated_J", "dissipated_per_cycle_J",
           "stderr_per_cycle_J", "n_particles", "n_slots", "wall_time_s", "status",
           "n_requested", "dt_s", "settle_used_s", "steady", "law", "fill_basis", "gear_preset")
KEY = ("rpm", "diameter_mm", "fill", "restitution", "load_class", "excitation", "holes", "seeds",
       "settle_s", "duration_s", "law", "fill_basis", "gear_preset")
# model choices a file written before they were columns holds at their defaults
MODEL_DEFAULTS = {"law": "hertz", "fill_basis": "bulk", "gear_preset": "physical"}


def _key(row) -> tuple:
    out: list = []
    for k in KEY:
        v = (row.get(k) or MODEL_DEFAULTS[k]) if k in MODEL_DEFAULTS else row[k]
        if k in ("excitation", *MODEL_DEFAULTS):
            out.append(str(v))
        elif k in ("load_class", "holes", "seeds"):
            out.append(int(float(v)))
        elif k == "settle_s" and v == "auto":
            out.append(v)
        else:
            out.append(round(float(v), 9))
    return tuple(out)


def _get(row, key):
    """``row[key]``; a dotted key reads nested dicts (``"dissipated_J.total"``, ``"carrier.De"``)."""
    v = row
    for k in key.split("."):
        v = v[k]
    return v


def _rows_of(rows):
    """Summary dicts from :class:`SimulationResult` objects or dicts."""
    return [getattr(r, "summary", r) for r in rows]


def aggregate(rows, x: str, value, by: str | tuple | None = None) -> dict:
    """Ensemble statistics of ``value`` over the rows that share ``(by, x)``.

    Args:
        rows: result summaries (``SimulationResult.summary`` dicts, or results).
        x: the key on the abscissa (e.g. ``"diameter_mm"``).
        value: a (dotted) key or a callable ``row -> float``.
        by: the key that separates the curves (None: one curve), or a tuple of keys (a curve
            per combination; the group is then the tuple of values).

    Returns:
        ``{group: {"x": (k,), "mean": (k,), "stderr": (k,), "n": (k,)}}`` with numpy arrays
        sorted by x; ``stderr`` is the standard error over the rows (ddof 1; NaN for one row).
    """
    fn = value if callable(value) else (lambda r: _get(r, value))
    groups: dict = {}
    for r in _rows_of(rows):
        g = (None if by is None else tuple(_get(r, k) for k in by) if isinstance(by, (tuple, list))
             else _get(r, by))
        groups.setdefault(g, {}).setdefault(float(_get(r, x)), []).append(float(fn(r)))
    out = {}
    for g in sorted(groups, key=lambda v: (v is None, v)):
        xs = sorted(groups[g])
        vals = [np.asarray(groups[g][k]) for k in xs]
        out[g] = {
            "x": np.asarray(xs),
            "mean": np.array([v.mean() for v in vals]),
            "stderr": np.array([v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else np.nan
                                for v in vals]),
            "n": np.array([v.size for v in vals]),
        }
    return out


def read_sweep_csv(path) -> list[dict]:
    """Rows of a ``gearpd sweep`` CSV with numbers parsed (``None`` for empty cells). A case that
    appears twice (the same key columns) is kept once, with a ``UserWarning``."""
    import csv
    import warnings

    out, seen, dropped = [], set(), 0
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            try:
                key = _key(row)
            except (KeyError, TypeError, ValueError):  # an unfinished last line
                key = tuple(row.items())
            if key in seen:
                dropped += 1
                continue
            seen.add(key)
            parsed: dict = {}
            for k, v in row.items():
                try:
                    parsed[k] = float(v) if v not in ("", None) else None
                except ValueError:
                    parsed[k] = v
            out.append(parsed)
    if dropped:
        warnings.warn(f"read_sweep_csv: {dropped} duplicate row(s) dropped from {path} (the same "
                      "case written twice); the first of each is kept", UserWarning, stacklevel=2)
    return out


def sweep_optimum(rows, by: str = "rpm", *, z: float = 2.0) -> list[dict]:
    """The best diameter of each ``by`` group of ``gearpd sweep`` rows, with its statistical tie.

    Per group (each speed, or each load class) the diameter with the largest dissipation per
    mesh period, and the *tied set*: every diameter whose mean is within ``z`` combined standard
    errors of the best, ``best − E_d < z √(se_best² + se_d²)`` — diameters the ensemble cannot
    tell apart from the optimum. Rows without a result (infeasible designs) are left out.

    Args:
        rows: dicts with ``diameter_mm``, ``by``, ``dissipated_per_cycle_J`` (J) and
            ``stderr_per_cycle_J`` (:func:`read_sweep_csv`).
        by: the grouping key (``"rpm"``, ``"load_class"``, …).
        z: the tie threshold in combined standard errors (> 0).

    Returns:
        ``[{by: value, "optimum_diameter_mm", "dissipated_per_cycle_J", "stderr_per_cycle_J",
        "tied_mm": [diameters], "diameters_mm": [all diameters of the group]}, …]`` sorted by
        ``by``.
    """
    if not z > 0:
        raise ValueError(f"z: expected a positive number of standard errors, got {z!r}")
    groups: dict = {}
    for r in rows:
        if r.get("dissipated_per_cycle_J") is None:
            continue
        if by not in r or "diameter_mm" not in r:
            raise ValueError(f"rows: a row lacks {by!r} or 'diameter_mm': {sorted(r)}")
        groups.setdefault(r[by], []).append(r)
    if not groups:
        raise ValueError("rows: no row with a dissipation result")
    out = []
    for g in sorted(groups):
        rs = sorted(groups[g], key=lambda r: r["diameter_mm"])
        e = np.array([r["dissipated_per_cycle_J"] for r in rs], float)
        se = np.array([r.get("stderr_per_cycle_J") or 0.0 for r in rs], float)
        i = int(np.argmax(e))
        tied = [rs[k]["diameter_mm"] for k in range(len(rs))
                if e[i] - e[k] < z * math.hypot(se[i], se[k]) or k == i]
        out.append({by: g, "optimum_diameter_mm": rs[i]["diameter_mm"],
                    "dissipated_per_cycle_J": float(e[i]), "stderr_per_cycle_J": float(se[i]),
                    "tied_mm": tied, "diameters_mm": [r["diameter_mm"] for r in rs]})
    return out
