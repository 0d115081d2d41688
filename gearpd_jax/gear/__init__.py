"""The gear pair and its mesh as the DEM's excitation.

:mod:`.geometry` (spur-gear geometry and inertia), :mod:`.mesh` (time-varying mesh
stiffness), :mod:`.torsional` (the torsional model, diffrax), :mod:`.excitation` (the driven
gear's kinematics as an :class:`~gearpd_jax.dem.excitation.AbstractExcitation`),
:mod:`.carrier_params` (the equivalent carrier's fits, Eqs. 7–12) and :mod:`.paper` (the
reference study's published numbers).
"""

from gearpd_jax._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "GearPair": "geometry",
    "mesh_stiffness": "mesh", "mean_mesh_stiffness": "mesh",
    "iso_stiffness": "mesh",
    "TorsionalParams": "torsional", "TorsionalSolution": "torsional",
    "solve_torsional": "torsional", "steady_metrics": "torsional", "torsional_preset": "torsional:preset",
    "load_torque": "torsional", "LOAD_CLASSES": "paper", "mesh_period": "paper",
    "GearExcitation": "excitation", "make_gear_excitation": "excitation",
    "carrier_params_at": "carrier_params", "equivalent_mass": "carrier_params",
    "mass_eq10": "carrier_params", "mass_table5": "carrier_params",
    "mass_from_frequencies": "carrier_params", "stiffness_from_frequency": "carrier_params",
    "paper": "paper:",
})
