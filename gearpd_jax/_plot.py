"""Figures: the one plotting module behind the notebooks and the command line.

Each function returns a matplotlib ``Figure`` and draws SI quantities with their units.
"""

from __future__ import annotations

import math

import numpy as np


def plot_carrier_params(rpm=None, *, me_fit: str = "auto", overlay_paper: bool = True):
    """Equivalent carrier mass, stiffness and damping vs speed (the paper's Fig. 7, Tables 1, 2, 5).

    Args:
        rpm: speeds in rev/min (default 0–1200 in steps of 25).
        me_fit: the Me fit (``auto``, ``eq10``, ``table5``), see :func:`carrier_params_at`.
        overlay_paper: mark the paper's Tables 1, 2 (0–800 rpm) and 5 (200–1200 rpm).
    """
    import matplotlib.pyplot as plt

    from . import _paper
    from ._carrier_params import carrier_params_at

    rpm = np.arange(0.0, 1201.0, 25.0) if rpm is None else np.asarray(rpm, float)
    rows = [carrier_params_at(float(n), me_fit=me_fit) for n in rpm]
    me = np.array([float(r.mass) for r in rows])
    ke = np.array([float(r.stiffness) for r in rows])
    ce = np.array([float(r.damping) for r in rows])
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    panels = [
        (me, "equivalent mass $M_e$ (kg)", _paper.TABLE1_ME_KG, _paper.TABLE5_ME_KG),
        (ke, "equivalent stiffness $K_e$ (N/m)", _paper.TABLE2_KE_N_PER_M, _paper.TABLE5_KE_N_PER_M),
        (ce, "equivalent damping $C_e$ (N·s/m)", _paper.TABLE2_CE_N_S_PER_M, _paper.TABLE5_CE_N_S_PER_M),
    ]
    for ax, (y, label, t12, t5) in zip(axes, panels):
        ax.plot(rpm, y, "-", color="C0", label=f"gearpd-jax (Me fit: {me_fit})")
        if overlay_paper:
            ax.plot(_paper.TABLE1_RPM, t12, "o", mfc="none", color="C1", label="paper, Tables 1–2")
            ax.plot(_paper.TABLE5_RPM, t5, "s", mfc="none", color="C3", label="paper, Table 5")
        ax.set_xlabel("speed (rpm)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig


# --- gear dynamics (notebook 2, ``gearpd excitation --plot``) ------------------------------------
DEG = 180.0 / np.pi


def _deg_axis(ax, label: str):
    """A right-hand axis in degrees beside an axis in radians (the paper quotes °/s, °/s²)."""
    sec = ax.secondary_yaxis("right", functions=(lambda y: y * DEG, lambda y: y / DEG))
    sec.set_ylabel(label)
    return sec


def _as_mapping(solutions):
    if hasattr(solutions, "items"):
        return dict(solutions)
    return {None: solutions}


def _last_period(ts, period):
    """Mask of the samples in the last whole mesh period (as :func:`steady_metrics` uses)."""
    return ts >= ts[-1] - period + 1e-12


def _class_title(key, rpm) -> str:
    from ._torsional import LOAD_CLASSES

    if key in LOAD_CLASSES:
        return f"load class {key} ({LOAD_CLASSES[key]:g} N·m), {rpm:g} rpm"
    return f"{rpm:g} rpm" if key is None else f"{key}, {rpm:g} rpm"


def plot_gear_dynamics(solutions, rpm: float = 600.0, gear=None, *, steady_from: float = 0.15,
                       paper: bool = True):
    """Driven-gear speed and angular acceleration from rest and over the last mesh period (the
    paper's Figs. 9–11), one row per load class.

    Columns: speed from rest with the driving speed (Fig. 9); speed over the last whole mesh
    period (Fig. 10); angular acceleration from rest (Fig. 11); acceleration over the last mesh
    period with ±mean |α| over the steady window. Axes in rad/s and rad/s² (right-hand axes in
    °/s, °/s², the paper's units). With ``paper`` and rpm = 600, the paper's Adams values
    (Sec. 3.2–3.3; ``_paper.ADAMS_600RPM``) are drawn in red for classes 3 and 7.

    Args:
        solutions: ``{load_class: TorsionalSolution}`` (or one solution), sampled from t = 0 on
            a uniform grid reaching past ``steady_from`` by at least a mesh period.
        rpm: driving-gear speed, rev/min.
        gear: the :class:`GearPair` (default ``GearPair()``), for the mesh period.
        steady_from: start of the steady window, s (means over [steady_from, end]).
        paper: overlay the paper's numbers where it gives them.
    """
    import matplotlib.pyplot as plt

    from . import _paper
    from ._gear import GearPair

    gear = GearPair() if gear is None else gear
    sols = _as_mapping(solutions)
    period = float(gear.mesh_period(rpm))
    fig, axes = plt.subplots(len(sols), 4, figsize=(16, 3.4 * len(sols)), squeeze=False,
                             constrained_layout=True)
    for row, (key, sol) in zip(axes, sols.items()):
        ts = np.asarray(sol.ts)
        w, a = np.asarray(sol.omega), np.asarray(sol.alpha)
        last = _last_period(ts, period)
        steady = ts >= steady_from - 1e-12
        mean_w = float(np.mean(w[steady]))
        mean_a = float(np.mean(np.abs(a[steady])))
        ref = _paper.ADAMS_600RPM.get(key) if (paper and abs(rpm - 600.0) < 1e-9) else None

        ax = row[0]
        ax.plot(ts, w, lw=0.6, color="C0", label="driven gear")
        ax.plot(ts, np.asarray(sol.driving_omega), lw=0.9, ls="--", color="k", label="driving gear")
        ax.axvspan(ts[last][0], ts[-1], color="C2", alpha=0.3, label="last mesh period")
        ax.set(xlabel="t (s)", ylabel="speed (rad/s)", title=f"speed, {_class_title(key, rpm)}")
        _deg_axis(ax, "(°/s)")
        ax.legend(fontsize=7, loc="lower right")

        ax = row[1]
        t1 = ts[last]
        ax.plot(t1, w[last], lw=1.0, color="C0", label="gearpd-jax")
        ax.axhline(mean_w, color="C0", lw=0.6, ls=":")
        text = (f"ours: {w[last].min() * DEG:.0f}–{w[last].max() * DEG:.0f} °/s, "
                f"mean {mean_w * DEG:.1f} °/s")
        if ref is not None:
            lo, hi = ref["speed_range_deg_s"]
            ax.axhspan(lo / DEG, hi / DEG, color="C3", alpha=0.12, label="paper range (Adams)")
            ax.axhline(ref["mean_speed_deg_s"] / DEG, color="C3", lw=0.8, ls="--",
                       label="paper mean")
            text += f"\npaper: {lo:.0f}–{hi:.0f} °/s, mean {ref['mean_speed_deg_s']:g} °/s"
        ax.text(0.02, 0.03, text, transform=ax.transAxes, fontsize=7, va="bottom")
        ax.set(xlabel="t (s)", ylabel="driven speed (rad/s)",
               title=f"one mesh period ({1e3 * period:.2f} ms)")
        _deg_axis(ax, "(°/s)")
        ax.legend(fontsize=7, loc="upper right")

        ax = row[2]
        ax.plot(ts, a, lw=0.4, color="C1", label="driven gear")
        ax.set(xlabel="t (s)", ylabel="angular acceleration (rad/s²)",
               title="angular acceleration from rest")
        _deg_axis(ax, "(°/s²)")

        ax = row[3]
        ax.plot(t1, a[last], lw=1.0, color="C1", label="gearpd-jax")
        ax.axhline(mean_a, color="C1", lw=0.8, ls=":", label="± mean |α| (ours)")
        ax.axhline(-mean_a, color="C1", lw=0.8, ls=":")
        text = f"ours: mean |α| {mean_a * DEG:.3g} °/s²"
        if ref is not None:
            pa = ref["mean_abs_accel_deg_s2"] / DEG
            ax.axhline(pa, color="C3", lw=0.8, ls="--", label="± mean |α| (paper)")
            ax.axhline(-pa, color="C3", lw=0.8, ls="--")
            text += f"\npaper: {ref['mean_abs_accel_deg_s2']:.3g} °/s²"
        ax.text(0.02, 0.03, text, transform=ax.transAxes, fontsize=7, va="bottom")
        ax.set(xlabel="t (s)", ylabel="angular acceleration (rad/s²)",
               title="acceleration, one mesh period")
        _deg_axis(ax, "(°/s²)")
        ax.legend(fontsize=7, loc="upper right")
    return fig


_MESH_STIFFNESS_JIT = []


def _jitted_mesh_stiffness():
    """One compiled k(gear, s, width, model) per model for the whole session (eager evaluation of
    the potential-energy integrals takes seconds)."""
    if not _MESH_STIFFNESS_JIT:
        import equinox as eqx

        from ._mesh_stiffness import mesh_stiffness

        _MESH_STIFFNESS_JIT.append(eqx.filter_jit(mesh_stiffness))
    return _MESH_STIFFNESS_JIT[0]


def plot_mesh_stiffness(solutions, rpm: float = 600.0, gear=None, *, periods: int = 2,
                        transition_width: float = 0.01):
    """Mesh stiffness and dynamic transmission error.

    Panels: (a) k(t) seen by the solution over the last ``periods`` mesh periods; (b) the
    dynamic transmission error x = r_b1 θ1 − r_b2 θ2 over the same window for each solution,
    with the static deflection F̄/k(t) under its mean mesh force (dashed); (c) k against the mesh
    phase s for both stiffness models (potential energy, ISO 6336), sharp (width 0) and smoothed
    (``transition_width``), with their means.

    Args:
        solutions: ``{load_class: TorsionalSolution}`` (or one solution).
        rpm: driving-gear speed, rev/min.
        gear: the :class:`GearPair` (default ``GearPair()``).
        periods: mesh periods shown in (a) and (b).
        transition_width: smoothing of the single/double transitions in (c), fraction of the base
            pitch.
    """
    import matplotlib.pyplot as plt

    from ._gear import GearPair

    gear = GearPair() if gear is None else gear
    sols = _as_mapping(solutions)
    period = float(gear.mesh_period(rpm))
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.8), constrained_layout=True)
    first = next(iter(sols.values()))
    ts = np.asarray(first.ts)
    win = _last_period(ts, periods * period)
    ax = axes[0]
    ax.plot(ts[win], np.asarray(first.stiffness)[win], color="C0", lw=1.0, label="k(t)")
    ax.set(xlabel="t (s)", ylabel="mesh stiffness (N/m)",
           title=f"mesh stiffness, {rpm:g} rpm (ε_α = {float(gear.contact_ratio):.3f})")
    ax.legend(fontsize=7)
    ax = axes[1]
    for i, (key, sol) in enumerate(sols.items()):
        t = np.asarray(sol.ts)
        wn = _last_period(t, periods * period)
        x = np.asarray(sol.dte)[wn]
        f_mean = float(np.mean(np.asarray(sol.mesh_force)[wn]))
        lab = "DTE" if key is None else f"DTE, class {key}"
        ax.plot(t[wn], 1e6 * x, color=f"C{i}", lw=1.0, label=lab)
        ax.plot(t[wn], 1e6 * f_mean / np.asarray(sol.stiffness)[wn], color=f"C{i}", lw=0.8,
                ls="--", label=f"F̄/k(t), F̄ = {f_mean:.0f} N")
    ax.set(xlabel="t (s)", ylabel="transmission error (µm)", title="dynamic transmission error")
    ax.legend(fontsize=7)
    ax = axes[2]
    s = np.linspace(0.0, 2.0, 801)
    k_of = _jitted_mesh_stiffness()
    for j, model in enumerate(("potential_energy", "iso")):
        # widths as arrays: traced, so the sharp and smoothed curves share one compilation
        k_sharp = np.asarray(k_of(gear, s, np.asarray(0.0), model))
        k = np.asarray(k_of(gear, s, np.asarray(float(transition_width)), model))
        ax.plot(s, k_sharp, color=f"C{j}", lw=0.6, ls=":")
        ax.plot(s, k, color=f"C{j}", lw=1.2,
                label=f"{model.replace('_', ' ')}: mean {np.mean(k[:-1]):.3g} N/m")
    ax.set(xlabel="mesh phase s (base pitches rolled)", ylabel="mesh stiffness (N/m)",
           title=f"k(s): sharp (dotted), width {transition_width:g} p_b")
    ax.legend(fontsize=7)
    return fig


def plot_load_classes(metrics, *, rpm: float = 600.0, paper: bool = True):
    """Mean |α| and speed-fluctuation width against the load class (the paper's Fig. 12).

    Args:
        metrics: ``{label: {load_class: steady_metrics(...) dict}}``, e.g. one entry per preset
            (values in rad/s, rad/s²).
        rpm: the speed of the runs (the paper's values are drawn only at 600 rpm).
        paper: overlay the paper's classes 3 and 7.
    """
    import matplotlib.pyplot as plt

    from . import _paper

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for i, (label, rows) in enumerate(metrics.items()):
        lc = sorted(rows)
        acc = [float(rows[c]["mean_abs_accel"]) for c in lc]
        width = [float(rows[c]["speed_max"]) - float(rows[c]["speed_min"]) for c in lc]
        axes[0].plot(lc, acc, "o-", color=f"C{i}", label=str(label))
        axes[1].plot(lc, width, "o-", color=f"C{i}", label=str(label))
    if paper and abs(rpm - 600.0) < 1e-9:
        ref = _paper.ADAMS_600RPM
        lc = sorted(ref)
        axes[0].plot(lc, [ref[c]["mean_abs_accel_deg_s2"] / DEG for c in lc], "s", ms=8,
                     mfc="none", color="C3", label="paper (Adams)")
        axes[1].plot(lc, [(ref[c]["speed_range_deg_s"][1] - ref[c]["speed_range_deg_s"][0]) / DEG
                          for c in lc], "s", ms=8, mfc="none", color="C3", label="paper (Adams)")
    axes[0].set(xlabel="load class (Table 3)", ylabel="mean |α| (rad/s²)",
                title=f"mean angular acceleration, {rpm:g} rpm")
    axes[1].set(xlabel="load class (Table 3)", ylabel="speed range in a mesh period (rad/s)",
                title="speed fluctuation (max − min, last mesh period)")
    _deg_axis(axes[0], "(°/s²)")
    _deg_axis(axes[1], "(°/s)")
    for ax in axes:
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    return fig


# --- particle motion (notebook 3, ``gearpd simulate --plot``) ------------------------------------
def _kinetic(mass, vel):
    return 0.5 * np.asarray(mass) * np.sum(np.asarray(vel) ** 2, axis=1)


def _ke_norm(kes):
    from matplotlib.colors import LogNorm

    allk = np.concatenate([np.ravel(k) for k in kes])
    pos = allk[allk > 0]
    if pos.size == 0:
        return LogNorm(1e-12, 1e-11)
    hi = float(pos.max())
    return LogNorm(max(float(pos.min()), hi * 1e-4), hi)


def _draw_particles(ax, centres, radius, ke, norm, cmap, cavity_radius=None, depth=None):
    """Discs of the true radius (mm) coloured by kinetic energy; deeper ones drawn first."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle, Rectangle

    order = np.argsort(centres[:, 2]) if centres.shape[1] > 2 else np.arange(len(centres))
    patches = [Circle((1e3 * centres[i, 0], 1e3 * centres[i, 1]), 1e3 * radius[i]) for i in order]
    coll = PatchCollection(patches, cmap=cmap, norm=norm, edgecolor="k", linewidth=0.2)
    coll.set_array(np.clip(ke[order], norm.vmin, None))
    ax.add_collection(coll)
    if cavity_radius is not None and depth is None:
        ax.add_patch(Circle((0, 0), 1e3 * cavity_radius, fill=False, color="k", lw=1.0))
    if cavity_radius is not None and depth is not None:
        ax.add_patch(Rectangle((-1e3 * cavity_radius, -0.5e3 * depth), 2e3 * cavity_radius,
                               1e3 * depth, fill=False, color="k", lw=1.0))
    ax.set_aspect("equal")
    ax.autoscale_view()
    return coll


def _snapshot_data(result):
    snaps = list(result.snapshots) if result.snapshots else [
        (float(result.state.t), np.asarray(result.state.pos), np.asarray(result.state.vel))]
    radius = np.asarray(result.model.radius)
    mass = np.asarray(result.model.mass)
    cav = result.model.cavity
    return snaps, radius, mass, float(cav.radius), float(cav.depth)


def plot_particle_snapshots(result, *, n: int = 8, view: str = "xz", cmap: str = "coolwarm"):
    """The bed over the last ``n`` snapshots (the paper's Fig. 15: one mesh period).

    Hole frame: x radially outward from the gear axis, y along the rotation, z along the gear
    axis. ``view="xz"`` (default) shows the hole from the side (the whole bed against the outer
    wall x = +R), ``"xy"`` its cross-section. Particles are drawn at their true radius, coloured
    by their translational kinetic energy relative to the gear (J, one logarithmic scale for all
    panels; blue low, red high as in the paper). Times are given from the first panel shown.

    Args:
        result: a :class:`SimulationResult` (``simulate(..., snapshots=...)``), or any object
            with ``snapshots`` [(t s, pos (N, 3) m, vel (N, 3) m/s)], ``model.radius``,
            ``model.mass`` and ``model.cavity``.
        n: number of (latest) snapshots shown.
        view: ``"xz"`` (side) or ``"xy"`` (cross-section).
        cmap: matplotlib colour map.
    """
    import matplotlib.pyplot as plt

    if view not in ("xz", "xy"):
        raise ValueError(f"view must be 'xz' or 'xy', got {view!r}")
    snaps, radius, mass, rc, depth = _snapshot_data(result)
    snaps = snaps[-n:]
    kes = [_kinetic(mass, v) for _, _, v in snaps]
    norm = _ke_norm(kes)
    cols = min(8 if view == "xz" else 4, len(snaps))
    rows = int(np.ceil(len(snaps) / cols))
    w, h = (1.9, 3.6) if view == "xz" else (3.0, 3.0)
    fig, axes = plt.subplots(rows, cols, figsize=(w * cols + 1.2, h * rows), squeeze=False,
                             sharex=True, sharey=True, constrained_layout=True)
    t0 = snaps[0][0]
    coll = None
    for k, (ax, (t, pos, _), ke) in enumerate(zip(axes.flat, snaps, kes)):
        pos = np.asarray(pos)
        if view == "xz":
            coll = _draw_particles(ax, pos[:, [0, 2, 1]], radius, ke, norm, cmap, rc, depth)
            ax.set(xlim=(-1.05e3 * rc, 1.05e3 * rc), ylim=(-0.52e3 * depth, 0.52e3 * depth))
        else:
            coll = _draw_particles(ax, pos, radius, ke, norm, cmap, rc)
            ax.set(xlim=(-1.08e3 * rc, 1.08e3 * rc), ylim=(-1.08e3 * rc, 1.08e3 * rc))
        ax.set_title(f"+{1e3 * (t - t0):.2f} ms", fontsize=8)
        if k % cols == 0:
            ax.set_ylabel("z, gear axis (mm)" if view == "xz" else "y, along rotation (mm)")
        if k >= (rows - 1) * cols:
            ax.set_xlabel("x, outward (mm)")
    for ax in list(axes.flat)[len(snaps):]:
        ax.set_axis_off()
    fig.colorbar(coll, ax=axes, label="kinetic energy relative to the gear (J)", shrink=0.8)
    fig.suptitle(f"snapshots from t = {t0:.4f} s (x radially outward from the gear axis)",
                 fontsize=9)
    return fig


def plot_particle_bed(result, *, cmap: str = "coolwarm"):
    """The bed pressed against the outer wall by the centrifugal field (the paper's Fig. 14).

    Panels: (a) the last snapshot's cross-section (x radially outward, y along the rotation) and
    (b) its side view (x, z along the gear axis), coloured by kinetic energy relative to the gear
    (J); (c) the distribution of the particle centres' radial coordinate x over all snapshots
    (the bed sits at x > 0); (d) the bed's kinetic energy and the cumulative dissipation against
    time over the measured window (from ``result.records``; omitted when there are none).

    Args:
        result: a :class:`SimulationResult` (or an object like it, see
            :func:`plot_particle_snapshots`).
        cmap: matplotlib colour map.
    """
    import matplotlib.pyplot as plt

    snaps, radius, mass, rc, depth = _snapshot_data(result)
    t, pos, vel = snaps[-1]
    pos = np.asarray(pos)
    ke = _kinetic(mass, vel)
    norm = _ke_norm([ke])
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.0), constrained_layout=True,
                             gridspec_kw={"width_ratios": [1, 1.6, 1.1, 1.3]})
    coll = _draw_particles(axes[0], pos, radius, ke, norm, cmap, rc)
    axes[0].set(xlim=(-1.08e3 * rc, 1.08e3 * rc), ylim=(-1.08e3 * rc, 1.08e3 * rc),
                xlabel="x, radially outward (mm)", ylabel="y (mm)",
                title=f"cross-section, t = {t:.4f} s")
    side = pos[:, [0, 2, 1]]  # draw (x, z), depth-sorted by y
    _draw_particles(axes[1], side, radius, ke, norm, cmap, rc, depth)
    axes[1].set(xlabel="x, radially outward (mm)", ylabel="z, along the gear axis (mm)",
                title="side view")
    fig.colorbar(coll, ax=axes[:2], label="kinetic energy relative to the gear (J)", shrink=0.85)
    xs = np.concatenate([1e3 * np.asarray(p)[:, 0] for _, p, _ in snaps])
    axes[2].hist(xs, bins=np.linspace(-1e3 * rc, 1e3 * rc, 31), color="C0")
    axes[2].axvline(0.0, color="k", lw=0.6)
    axes[2].set(xlabel="radial coordinate x of the centres (mm)", ylabel="count",
                title=f"bed position (mean x = {np.mean(xs):+.2f} mm)")
    rec = getattr(result, "records", None) or {}
    ax = axes[3]
    if "t" in rec and len(rec["t"]):
        tt = np.asarray(rec["t"])
        ax.plot(tt, np.asarray(rec["kinetic"]), color="C0", lw=0.8, label="kinetic energy")
        ax.set(xlabel="t (s)", ylabel="kinetic energy of the bed (J)",
               title="measured window")
        d = sum(np.asarray(rec[k]) for k in ("dissip_normal", "dissip_tangential", "dissip_rolling"))
        ax2 = ax.twinx()
        ax2.plot(tt, d, color="C3", lw=1.0, label="dissipated (cumulative)")
        ax2.set_ylabel("dissipated energy (J)")
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")
    else:
        ax.set_axis_off()
    return fig


# --- dissipation vs particle size and speed (notebook 4) -----------------------------------------
SPLIT = ("normal", "tangential", "rolling")
_LABELS = {
    "diameter_mm": "particle diameter (mm)",
    "rpm": "speed (rpm)",
    "load_class": "load class",
    "sine_accel": "shaker amplitude (m/s²)",
    "fill": "filling rate ψ",
}


def _get(row, key):
    """``row[key]``; a dotted key reads nested dicts (``"dissipated_J.total"``, ``"carrier.De"``)."""
    v = row
    for k in key.split("."):
        v = v[k]
    return v


def _rows_of(rows):
    """Summary dicts from :class:`SimulationResult` objects or dicts."""
    return [getattr(r, "summary", r) for r in rows]


def aggregate(rows, x: str, value, by: str | None = None) -> dict:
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
            for k in range(1, int(t_end / (1e3 * mesh_period)) + 1):
                ax.axvline(1e3 * mesh_period * k, color="0.6", lw=0.5, ls=":")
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


def plot_dissipation_sweep(rows, *, x: str = "diameter_mm", by: str | None = None,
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

    from . import _paper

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


def read_sweep_csv(path) -> list[dict]:
    """Rows of a ``gearpd sweep`` CSV with numbers parsed (``None`` for empty cells). A case that
    appears twice (the same key columns) is kept once, with a ``UserWarning``."""
    import csv
    import warnings

    from ._sweep import _key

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
            parsed = {}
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


def plot_design_map(panels: dict, *, z: float = 2.0, paper: bool = True):
    """Optimum diameter against speed and load — the design map (notebook 05).

    Args:
        panels: ``{by: rows}``, e.g. ``{"rpm": speed-sweep rows, "load_class": load rows}``
            (:func:`read_sweep_csv`); one panel per entry.
        z: tie threshold of :func:`sweep_optimum`.
        paper: shade the paper's optimum band (4–5 mm).

    Each panel: the best diameter (filled marker) and the diameters tied with it within ``z``
    combined standard errors (small open markers joined by a bar) — where the bar is long the
    ensemble does not resolve the optimum.
    """
    import matplotlib.pyplot as plt

    from . import _paper

    if not panels:
        raise ValueError("panels: expected at least one {by: rows} entry")
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.9),
                             constrained_layout=True, squeeze=False)
    for ax, (by, rows) in zip(axes[0], panels.items()):
        opt = sweep_optimum(rows, by, z=z)
        xs = [o[by] for o in opt]
        for o in opt:
            ax.plot([o[by]] * 2, [min(o["tied_mm"]), max(o["tied_mm"])], color="C0", lw=6,
                    alpha=0.25, solid_capstyle="butt")
            ax.plot([o[by]] * len(o["tied_mm"]), o["tied_mm"], "o", mfc="none", color="C0", ms=5)
        ax.plot(xs, [o["optimum_diameter_mm"] for o in opt], "o-", color="C0", ms=8,
                label="best diameter (largest mean)")
        ax.plot([], [], color="C0", lw=6, alpha=0.25, label=f"tied within {z:g} s.e.")
        if paper:
            lo, hi = _paper.DEM_OPTIMUM_DIAMETER_MM
            ax.axhspan(lo, hi, color="C3", alpha=0.1, label="paper's optimum (4–5 mm)")
        allds = sorted({d for o in opt for d in o["diameters_mm"]})
        ax.set(xlabel=_label(by), ylabel="optimum particle diameter (mm)",
               ylim=(min(allds) - 0.5, max(allds) + 0.5), xticks=xs,
               title=f"optimum diameter vs {_label(by).split(' (')[0]}")
        ax.grid(alpha=0.3)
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

    from . import _paper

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

    from . import _paper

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


def plot_search(result: dict, iterates=None):
    """The optimum search against the brute-force sweep (notebook 05).

    Args:
        result: the object ``gearpd optimize --compare-bruteforce --json`` prints (``optimum``,
            ``bruteforce.curve``, ``cost_simulation_equivalents``).
        iterates: rows of ``iterates.jsonl`` (``design``, ``objective`` in J per mesh cycle,
            ``start``, ``iteration``); default: none drawn.

    Left: dissipation per mesh cycle (J) vs diameter (mm), the sweep with ± one standard error
    over the ensemble (capped counts hollow), the search's iterates joined in order; right: the
    cost of each in simulation-equivalents.
    """
    import matplotlib.pyplot as plt

    curve = result["bruteforce"]["curve"]
    d = np.array([c["diameter_mm"] for c in curve], float)
    e = np.array([c["dissipated_per_cycle_J"] for c in curve], float)
    se = np.array([c.get("stderr_per_cycle_J", 0.0) for c in curve], float)
    capped = np.array([str(c.get("status", "")).startswith("capped") for c in curve])
    fig, (ax, axc) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True,
                                  gridspec_kw={"width_ratios": [3, 1]})
    ax.errorbar(d[~capped], e[~capped], yerr=se[~capped], fmt="o-", color="C0", capsize=3,
                label="brute force (± SE over seeds)")
    if capped.any():
        ax.errorbar(d[capped], e[capped], yerr=se[capped], fmt="o", mfc="none", color="C0",
                    capsize=3, label="brute force, count capped at the packable number")
    if iterates:
        for s in sorted({int(r.get("start", 0)) for r in iterates}):
            rows = sorted((r for r in iterates if int(r.get("start", 0)) == s),
                          key=lambda r: r["iteration"])
            x = [r["design"]["diameter"] for r in rows]
            y = [r["objective"] for r in rows]
            ax.plot(x, y, "s--", color=f"C{1 + s}", label=f"search iterates (start {s})")
            for r, xi, yi in zip(rows, x, y):
                ax.annotate(str(r["iteration"]), (xi, yi), textcoords="offset points", xytext=(4, 4),
                            fontsize=7)
    opt = result["optimum"]
    ax.axvline(opt["diameter_mm"], color="C3", lw=1, label=f"search optimum {opt['diameter_mm']:.2f} mm")
    ax.axvline(result["bruteforce"]["optimum_diameter_mm"], color="C0", lw=1, ls=":",
               label=f"brute-force optimum {result['bruteforce']['optimum_diameter_mm']:.2f} mm")
    ax.set_xlabel("particle diameter (mm)")
    ax.set_ylabel("dissipation per mesh cycle (J)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    costs = [result["cost_simulation_equivalents"], result["bruteforce"]["cost_simulation_equivalents"]]
    axc.bar(["search", "brute force"], costs, color=["C3", "C0"])
    axc.set_ylabel("cost (simulation-equivalents)")
    return fig
