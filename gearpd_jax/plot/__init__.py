"""Figures (each function returns a matplotlib ``Figure``; the notebooks and ``gearpd ... --plot``
use them). The paper's figure each one redraws is in its docstring.

:mod:`.gear` (the gear model), :mod:`.particles` (the bed), :mod:`.dissipation` (dissipated
energy, collisions, the damping effect), :mod:`.design` (the design search)."""

from gearpd_jax._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "plot_carrier_params": "gear",
    "plot_gear_dynamics": "gear",
    "plot_mesh_stiffness": "gear",
    "plot_load_classes": "gear",
    "plot_particle_bed": "particles",
    "plot_particle_snapshots": "particles",
    "plot_dissipation_history": "dissipation",
    "plot_collision_counts": "dissipation",
    "plot_dissipation_sweep": "dissipation",
    "plot_dissipation_split": "dissipation",
    "plot_damping_effect": "dissipation",
    "plot_sweep_table": "dissipation",
    "plot_design_map": "design",
    "plot_search": "design",
})
