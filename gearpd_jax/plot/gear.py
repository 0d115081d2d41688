"""Figures of the gear model: the carrier's parameters (Fig. 7), the driven gear's motion
(Figs. 9–11), the mesh stiffness and the load classes (Fig. 12)."""

from __future__ import annotations

import numpy as np


def plot_carrier_params(rpm=None, *, me_fit: str = "auto", overlay_paper: bool = True):
    """Equivalent carrier mass, stiffness and damping vs speed (the paper's Fig. 7, Tables 1, 2, 5).

    Args:
        rpm: speeds in rev/min (default 0–1200 in steps of 25).
        me_fit: the Me fit (``auto``, ``eq10``, ``table5``), see :func:`carrier_params_at`.
        overlay_paper: mark the paper's Tables 1, 2 (0–800 rpm) and 5 (200–1200 rpm).
    """
    import matplotlib.pyplot as plt

    from gearpd_jax.gear import paper as _paper
    from gearpd_jax.gear.carrier_params import carrier_params_at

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
    from gearpd_jax.gear.torsional import LOAD_CLASSES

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

    from gearpd_jax.gear import paper as _paper
    from gearpd_jax.gear.geometry import GearPair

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


_MESH_STIFFNESS_JIT: list = []


def _jitted_mesh_stiffness():
    """One compiled k(gear, s, width, model) per model for the whole session (eager evaluation of
    the potential-energy integrals takes seconds)."""
    if not _MESH_STIFFNESS_JIT:
        import equinox as eqx

        from gearpd_jax.gear.mesh import mesh_stiffness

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

    from gearpd_jax.gear.geometry import GearPair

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

    from gearpd_jax.gear import paper as _paper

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
