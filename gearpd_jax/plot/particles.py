"""Figures of the particle bed: snapshots (Fig. 15) and the settled bed (Fig. 14), coloured by
kinetic energy relative to the gear."""

from __future__ import annotations

import numpy as np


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
    assert coll is not None  # at least one snapshot was drawn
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
