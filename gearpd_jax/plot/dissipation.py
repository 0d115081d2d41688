"""Figures of the dissipated energy: its history (Fig. 16), collision counts (Fig. 17), against
size or speed (Figs. 18–19), its split by mechanism, and the damping effect (Eq. 17)."""

from __future__ import annotations

import numpy as np

from gearpd_jax.design.tables import _rows_of, aggregate

# --- dissipation vs particle size and speed (notebook 4) -----------------------------------------
SPLIT = ("normal", "tangential", "rolling")
_LABELS = {
    "diameter_mm": "particle diameter (mm)",
    "rpm": "speed (rpm)",
    "load_class": "load class",
    "sine_accel": "shaker amplitude (m/s²)",
    "fill": "filling rate ψ",
}


def _label(key):
    return _LABELS.get(key, key)


def _group_label(by, g):
    if by is None:
        return None
    if isinstance(by, (tuple, list)):
        return ", ".join(_group_label(k, v) for k, v in zip(by, g))
    if by == "diameter_mm":
        return f"{g:g} mm"
    if by == "rpm":
        return f"{g:g} rpm"
    if by == "load_class":
        return f"load class {g}"
    if by == "sine_accel":
        return f"shaker {g:g} m/s²"
    return f"{by} = {g}"


def plot_dissipation_history(results, *, labels=None, mesh_period: float | None = None):
    """Dissipated energy against time over the measured window (the paper's Fig. 16).

    Panels: (a) cumulative dissipation (J), total (solid) and its normal / tangential / rolling
    parts (thin) for each result; (b) the dissipation rate (W), the per-block difference of the
    cumulative total. Times are from the start of each measured window (ms); with
    ``mesh_period`` (s) the mesh periods are marked.

    Args:
        results: :class:`SimulationResult` objects (a list, or ``{label: result}``), of which
            only the ``records`` (``t`` and ``dissip_*`` columns) are used, or rows of
            :func:`run_cases` that kept a ``history`` (the same columns).
        labels: curve labels for a list (default: the diameter from each summary).
        mesh_period: mesh period, s, for the vertical marks.
    """
    import matplotlib.pyplot as plt

    if hasattr(results, "items"):
        labels, results = list(results.keys()), list(results.values())
    else:
        results = list(results)
        if labels is None:
            labels = [f"{_rows_of([r])[0]['diameter_mm']:g} mm"
                      if isinstance(_rows_of([r])[0], dict) else f"#{i}" for i, r in enumerate(results)]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.0), constrained_layout=True)
    t_end = 0.0
    for i, (lab, res) in enumerate(zip(labels, results)):
        rec = res.records if hasattr(res, "records") else res["history"]
        t = np.asarray(rec["t"])
        t0 = t[0] - (t[1] - t[0]) if t.size > 1 else 0.0  # the record is at the end of a block
        parts = {k: np.asarray(rec[f"dissip_{k}"]) for k in SPLIT}
        total = sum(parts.values())
        tm = 1e3 * (t - t0)
        t_end = max(t_end, float(tm[-1]))
        axes[0].plot(tm, total, color=f"C{i}", lw=1.4, label=f"{lab}: total")
        for k, ls in zip(SPLIT, (":", "--", "-.")):
            if np.any(parts[k]):
                axes[0].plot(tm, parts[k], color=f"C{i}", lw=0.7, ls=ls, label=f"{lab}: {k}")
        rate = np.diff(np.r_[0.0, total]) / np.diff(np.r_[t0, t])
        axes[1].plot(tm, rate, color=f"C{i}", lw=0.8, label=str(lab))
    if mesh_period:
        for ax in axes:
            for j in range(1, int(t_end / (1e3 * mesh_period)) + 1):
                ax.axvline(1e3 * mesh_period * j, color="0.6", lw=0.5, ls=":")
    axes[0].set(xlabel="time in the measured window (ms)", ylabel="dissipated energy (J)",
                title="cumulative dissipation")
    axes[1].set(xlabel="time in the measured window (ms)", ylabel="dissipation rate (W)",
                title="dissipation rate (per pair-list block)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def plot_collision_counts(rows, *, x: str = "diameter_mm"):
    """Collisions and energy per collision against the particle size (the paper's Fig. 17).

    Panels: (a) particle–particle and particle–wall collisions (contacts begun) over the
    measured window, ensemble mean ± standard error; (b) dissipated energy per collision (J).

    Args:
        rows: result summaries (or results) with ``collisions`` and ``dissipated_J``.
        x: the key on the abscissa.
    """
    import matplotlib.pyplot as plt

    pp = aggregate(rows, x, "collisions.particle_particle")[None]
    pw = aggregate(rows, x, "collisions.particle_wall")[None]
    per = aggregate(rows, x, lambda r: r["dissipated_J"]["total"] / max(
        1, r["collisions"]["particle_particle"] + r["collisions"]["particle_wall"]))[None]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    xs = pp["x"]
    w = 0.35 * (np.min(np.diff(xs)) if xs.size > 1 else 1.0)
    axes[0].bar(xs - w / 2, pp["mean"], w, yerr=np.nan_to_num(pp["stderr"]), color="C0",
                capsize=3, label="particle–particle")
    axes[0].bar(xs + w / 2, pw["mean"], w, yerr=np.nan_to_num(pw["stderr"]), color="C1",
                capsize=3, label="particle–wall")
    axes[0].set(xlabel=_label(x), ylabel="collisions in the window", title="collision counts")
    axes[1].errorbar(per["x"], per["mean"], yerr=per["stderr"], fmt="o-", color="C3", capsize=3)
    axes[1].set(xlabel=_label(x), ylabel="dissipated energy per collision (J)",
                title="energy per collision")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return fig


def plot_dissipation_sweep(rows, *, x: str = "diameter_mm", by: str | tuple | None = None,
                           quantity: str = "total", paper: bool = True, title: str | None = None):
    """Total dissipation against the particle diameter or the speed, one curve per group, with
    ensemble error bars (the paper's Figs. 18–19).

    Args:
        rows: result summaries (or results).
        x: abscissa key (``"diameter_mm"``, ``"rpm"``, …).
        by: key separating the curves (``"load_class"``, ``"diameter_mm"``, ``"rpm"``, …), or a
            tuple of keys (one curve per combination). Rows that differ in anything else that
            was varied are averaged into one point, so pass every varied key but ``x``.
        quantity: ``"total"`` (J over the measured window) or ``"per_cycle"`` (J per mesh
            period, ``dissipated_per_cycle_J``).
        paper: shade the paper's optimum band (4–5 mm) when ``x`` is the diameter.
        title: axes title.
    """
    import matplotlib.pyplot as plt

    from gearpd_jax.gear import paper as _paper

    if quantity not in ("total", "per_cycle"):
        raise ValueError(f"quantity must be 'total' or 'per_cycle', got {quantity!r}")
    key = "dissipated_J.total" if quantity == "total" else "dissipated_per_cycle_J"
    stats = aggregate(rows, x, key, by)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for i, (g, s) in enumerate(stats.items()):
        ax.errorbar(s["x"], s["mean"], yerr=s["stderr"], fmt="o-", color=f"C{i}", capsize=3,
                    label=_group_label(by, g))
    if paper and x == "diameter_mm":
        lo, hi = _paper.DEM_OPTIMUM_DIAMETER_MM
        ax.axvspan(lo, hi, color="C3", alpha=0.1, label="paper's optimum (4–5 mm)")
    ax.set(xlabel=_label(x),
           ylabel="dissipated energy in the window (J)" if quantity == "total"
           else "dissipated energy per mesh period (J)",
           title=title or f"dissipation vs {_label(x).split(' (')[0]}")
    ax.grid(alpha=0.3)
    if by is not None or paper:
        ax.legend(fontsize=7)
    return fig


def plot_sweep_table(rows, *, x: str = "diameter_mm", by: str | None = "load_class",
                     paper: bool = True, title: str | None = None):
    """Dissipation per mesh period from ``gearpd sweep`` rows (each row already an ensemble mean
    with its standard error ``stderr_per_cycle_J``), one curve per ``by`` — the paper's Figs. 18
    (``by="load_class"``) and 19 (``x="diameter_mm", by="rpm"``). Rows without a result
    (infeasible designs) are left out.

    Args:
        rows: dicts with ``x``, ``by``, ``dissipated_per_cycle_J``, ``stderr_per_cycle_J``
            (:func:`read_sweep_csv` of one or several CSVs).
        x: abscissa key; by: curve key (None: one curve).
        paper: shade the paper's optimum band (4–5 mm) when ``x`` is the diameter.
    """
    import matplotlib.pyplot as plt

    from gearpd_jax.gear import paper as _paper

    groups: dict = {}
    for r in rows:
        if r.get("dissipated_per_cycle_J") is None:
            continue
        groups.setdefault(None if by is None else r[by], []).append(r)
    if not groups:
        raise ValueError("rows: no row with a dissipation result")
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for i, g in enumerate(sorted(groups, key=lambda v: (v is None, v))):
        rs = sorted(groups[g], key=lambda r: r[x])
        ax.errorbar([r[x] for r in rs], [r["dissipated_per_cycle_J"] for r in rs],
                    yerr=[r.get("stderr_per_cycle_J") or 0.0 for r in rs], fmt="o-",
                    color=f"C{i % 10}", capsize=3,
                    label=_group_label(by, int(g) if by == "load_class" else g))
    if paper and x == "diameter_mm":
        lo, hi = _paper.DEM_OPTIMUM_DIAMETER_MM
        ax.axvspan(lo, hi, color="C3", alpha=0.1, label="paper's optimum (4–5 mm)")
    ax.set(xlabel=_label(x), ylabel="dissipated energy per mesh period (J)",
           title=title or f"dissipation vs {_label(x).split(' (')[0]}")
    ax.grid(alpha=0.3)
    if by is not None or paper:
        ax.legend(fontsize=7)
    return fig


def plot_dissipation_split(rows, *, x: str = "diameter_mm"):
    """The dissipation split into normal damping, tangential damping and sliding, and rolling
    friction: (a) stacked ensemble means (J), (b) the shares of the total.

    Args:
        rows: result summaries (or results) with ``dissipated_J`` {normal, tangential, rolling}.
        x: abscissa key.
    """
    import matplotlib.pyplot as plt

    parts = {k: aggregate(rows, x, f"dissipated_J.{k}")[None] for k in SPLIT}
    xs = parts["normal"]["x"]
    w = 0.6 * (np.min(np.diff(xs)) if xs.size > 1 else 1.0)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    bottom = np.zeros_like(xs)
    total = sum(parts[k]["mean"] for k in SPLIT)
    share_bottom = np.zeros_like(xs)
    for i, k in enumerate(SPLIT):
        m = parts[k]["mean"]
        axes[0].bar(xs, m, w, bottom=bottom, color=f"C{i}", label=k)
        share = np.divide(m, total, out=np.zeros_like(m), where=total > 0)
        axes[1].bar(xs, 100 * share, w, bottom=100 * share_bottom, color=f"C{i}", label=k)
        bottom = bottom + m
        share_bottom = share_bottom + share
    axes[0].set(xlabel=_label(x), ylabel="dissipated energy (J)", title="dissipation by mechanism")
    axes[1].set(xlabel=_label(x), ylabel="share of the total (%)", ylim=(0, 100),
                title="shares")
    for ax in axes:
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
    return fig


# --- damping effect (notebook 6) -----------------------------------------------------------------
def plot_damping_effect(rows, *, paper: bool = True):
    """The damping effect De (Eq. 17) from the carrier's acceleration with and without particles.

    Panels: (a) De (%) against the speed, one curve per diameter, ensemble mean ± standard
    error, with the paper's experiment (about 20 % at 600 rpm, more than 30 % at 1200 rpm: an
    upward arrow); (b) De against the diameter, one curve per speed, with the paper's best
    diameters (4 mm measured, 5 mm simulated); (c) the rms acceleration of the hole with and
    without particles (m/s²) against the speed. When some |De| exceeds 200 % the De axes are
    symmetric-logarithmic (linear within ±100 %).

    Args:
        rows: summaries of ``carrier=True`` runs (``carrier.De``, ``carrier.accel_rms_m_s2``,
            ``carrier.accel_rms_empty_m_s2``).
        paper: overlay the paper's experiment.
    """
    import matplotlib.pyplot as plt

    from gearpd_jax.gear import paper as _paper

    rows = [r for r in _rows_of(rows) if r.get("carrier", {}).get("De") is not None]
    if not rows:
        raise ValueError("rows: no result with a carrier (simulate with carrier=True)")
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.0), constrained_layout=True)
    def de(r):
        return 100.0 * r["carrier"]["De"]

    for i, (d, s) in enumerate(aggregate(rows, "rpm", de, "diameter_mm").items()):
        axes[0].errorbar(s["x"], s["mean"], yerr=s["stderr"], fmt="o-", color=f"C{i}", capsize=3,
                         label=f"gearpd-jax, {d:g} mm")
    for i, (n, s) in enumerate(aggregate(rows, "diameter_mm", de, "rpm").items()):
        axes[1].errorbar(s["x"], s["mean"], yerr=s["stderr"], fmt="o-", color=f"C{i}", capsize=3,
                         label=f"gearpd-jax, {n:g} rpm")
    for i, (d, s) in enumerate(aggregate(rows, "rpm", "carrier.accel_rms_m_s2", "diameter_mm").items()):
        axes[2].errorbar(s["x"], s["mean"], yerr=s["stderr"], fmt="o-", color=f"C{i}", capsize=3,
                         label=f"with particles, {d:g} mm")
    empty = aggregate(rows, "rpm", "carrier.accel_rms_empty_m_s2")[None]
    axes[2].plot(empty["x"], empty["mean"], "k--", lw=1.2, label="without particles")
    if paper:
        for n, v in _paper.EXPERIMENT_DE.items():
            lower = n in _paper.EXPERIMENT_DE_LOWER_BOUND
            axes[0].plot([n], [100 * v], marker="^" if lower else "s", ms=9, mfc="none",
                         color="C3", ls="none",
                         label=f"experiment, {n} rpm ({'>' if lower else '≈'}{100 * v:.0f} %)")
        axes[1].axvline(_paper.EXPERIMENT_BEST_DIAMETER_MM, color="C3", ls="--", lw=1.0,
                        label="best measured (4 mm)")
        axes[1].axvline(_paper.SIMULATION_BEST_DIAMETER_MM, color="C3", ls=":", lw=1.0,
                        label="best in the paper's simulation (5 mm)")
    all_de = np.array([de(r) for r in rows])
    for ax in axes[:2]:
        ax.axhline(0.0, color="k", lw=0.6)
        if np.max(np.abs(all_de)) > 200.0:  # a few wild values (short windows): keep ±100 % linear
            ax.set_yscale("symlog", linthresh=100.0)
    axes[0].set(xlabel="speed (rpm)", ylabel="damping effect De (%)", title="De vs speed (Eq. 17)")
    axes[1].set(xlabel="particle diameter (mm)", ylabel="damping effect De (%)",
                title="De vs particle diameter")
    axes[2].set(xlabel="speed (rpm)", ylabel="rms acceleration of the hole (m/s²)",
                title="carrier acceleration", yscale="log")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig
