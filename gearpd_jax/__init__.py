"""gearpd-jax: a differentiable DEM simulator for particle dampers in a rotating gear's holes.

Importing the package enables JAX's float64 mode (``jax_enable_x64``): verification runs in
double precision by default; pass ``precision=32`` in a :class:`SimulationConfig` for float32.
It also appends one XLA:CPU flag to ``XLA_FLAGS`` (measured faster; opt out with
``GEARPD_KEEP_XLA_FLAGS=1``, see :mod:`gearpd_jax._xla_flags`). The names below are loaded on
first use, so that ``import gearpd_jax`` (and ``gearpd --help``) does not import JAX.

Public API (all SI units unless a name says otherwise):

* :class:`SimulationConfig`, :func:`simulate`, :class:`SimulationResult` — run a case;
  :func:`shared_step` — one time step and pair-list cadence for a set of cases, so that they
  share one compiled program;
* :func:`build`, :func:`allocate_pairs`, :func:`initial_state`, :func:`run_blocks`,
  :func:`step` — the pure functional core (jit / grad / vmap);
* :class:`Model`, :class:`State`, :class:`Material`, :class:`Cavity`, :class:`CarrierParams`;
* contact laws :class:`HertzMindlin`, :class:`LinearSpringDashpot`,
  :class:`TabulatedSpringDashpot` (the paper's Table 4);
* excitations :class:`AbstractExcitation`, :class:`ConstantSpeed`, :class:`SineShaker`,
  :class:`Kinematics`, and the gear mesh: :func:`make_gear_excitation`, :class:`GearExcitation`;
* the gear model: :class:`GearPair`, :func:`mesh_stiffness`, :func:`mean_mesh_stiffness`,
  :func:`iso_stiffness`, :class:`TorsionalParams`, :func:`solve_torsional`,
  :func:`steady_metrics`, :func:`torsional_preset`, :func:`load_torque`;
* the equivalent carrier's parameters (Eqs. 7–12): :func:`carrier_params_at`,
  :func:`equivalent_mass`, :func:`mass_eq10`, :func:`mass_table5`,
  :func:`mass_from_frequencies`, :func:`stiffness_from_frequency`;
* closed forms: :func:`hertz_contact_time`, :func:`hertz_peak_overlap`,
  :func:`hertz_peak_force`, :func:`damping_beta`, :func:`particle_count`;
* figures (each returns a matplotlib ``Figure``; the notebooks and ``gearpd ... --plot`` use
  them): :func:`plot_carrier_params` (Fig. 7), :func:`plot_gear_dynamics` (Figs. 9–11),
  :func:`plot_mesh_stiffness`, :func:`plot_load_classes` (Fig. 12),
  :func:`plot_particle_bed` (Fig. 14), :func:`plot_particle_snapshots` (Fig. 15),
  :func:`plot_dissipation_history` (Fig. 16), :func:`plot_collision_counts` (Fig. 17),
  :func:`plot_dissipation_sweep` (Figs. 18–19), :func:`plot_dissipation_split`,
  :func:`plot_damping_effect` (Eq. 17), :func:`plot_search` (the optimum search against the
  brute-force sweep), :func:`plot_sweep_table` and :func:`plot_design_map` (from
  :func:`read_sweep_csv` rows; :func:`sweep_optimum`: best diameter per speed or load with its
  statistical tie), and :func:`aggregate` (ensemble mean and standard error of result summaries);
* many cases: :func:`run_cases` (a grid of :func:`simulate` runs, each summary appended to a
  JSON-lines file, resumable; seeds added until a target standard error), :func:`read_cases`
  and :func:`ensemble_stats` (mean and standard error of each ensemble of seeds);
* outputs: :func:`write_outputs` (result.json, energy.csv, VTK snapshots),
  :func:`write_vtk` (one legacy-VTK particle snapshot for ParaView).
"""

import os as _os
import sys as _sys

from . import _xla_flags

_xla_flags.configure()  # before JAX starts its CPU backend; see gearpd_jax/_xla_flags.py
# float64 by default: JAX reads this when it is imported; if it already was, set it directly
_os.environ["JAX_ENABLE_X64"] = "1"
if "jax" in _sys.modules:
    _sys.modules["jax"].config.update("jax_enable_x64", True)

# public name -> (module, name in it)
_EXPORTS = {
    "CarrierParams": ("_carrier", "CarrierParams"),
    "read_cases": ("_cases", "read_cases"),
    "run_cases": ("_cases", "run_cases"),
    "ensemble_stats": ("_cases", "ensemble_stats"),
    "Cavity": ("_cavity", "Cavity"),
    "SimulationConfig": ("_config", "SimulationConfig"),
    "AbstractContactLaw": ("_contact", "AbstractContactLaw"),
    "HertzMindlin": ("_contact", "HertzMindlin"),
    "LinearSpringDashpot": ("_contact", "LinearSpringDashpot"),
    "TabulatedSpringDashpot": ("_contact", "TabulatedSpringDashpot"),
    "carrier_params_at": ("_carrier_params", "carrier_params_at"),
    "equivalent_mass": ("_carrier_params", "equivalent_mass"),
    "mass_eq10": ("_carrier_params", "mass_eq10"),
    "mass_from_frequencies": ("_carrier_params", "mass_from_frequencies"),
    "mass_table5": ("_carrier_params", "mass_table5"),
    "stiffness_from_frequency": ("_carrier_params", "stiffness_from_frequency"),
    "AbstractExcitation": ("_excitation", "AbstractExcitation"),
    "ConstantSpeed": ("_excitation", "ConstantSpeed"),
    "Kinematics": ("_excitation", "Kinematics"),
    "SineShaker": ("_excitation", "SineShaker"),
    "GearPair": ("_gear", "GearPair"),
    "GearExcitation": ("_gear_excitation", "GearExcitation"),
    "make_gear_excitation": ("_gear_excitation", "make_gear_excitation"),
    "State": ("_integrate", "State"),
    "energies": ("_integrate", "energies"),
    "initial_state": ("_integrate", "initial_state"),
    "run_blocks": ("_integrate", "run_blocks"),
    "step": ("_integrate", "step"),
    "Material": ("_materials", "Material"),
    "damping_beta": ("_materials", "damping_beta"),
    "hertz_contact_time": ("_materials", "hertz_contact_time"),
    "hertz_peak_force": ("_materials", "hertz_peak_force"),
    "hertz_peak_overlap": ("_materials", "hertz_peak_overlap"),
    "iso_stiffness": ("_mesh_stiffness", "iso_stiffness"),
    "mean_mesh_stiffness": ("_mesh_stiffness", "mean_mesh_stiffness"),
    "mesh_stiffness": ("_mesh_stiffness", "mesh_stiffness"),
    "Model": ("_model", "Model"),
    "write_outputs": ("_io", "write_outputs"),
    "write_vtk": ("_io", "write_vtk"),
    "aggregate": ("_plot", "aggregate"),
    "plot_carrier_params": ("_plot", "plot_carrier_params"),
    "plot_collision_counts": ("_plot", "plot_collision_counts"),
    "plot_damping_effect": ("_plot", "plot_damping_effect"),
    "plot_dissipation_history": ("_plot", "plot_dissipation_history"),
    "plot_design_map": ("_plot", "plot_design_map"),
    "plot_dissipation_split": ("_plot", "plot_dissipation_split"),
    "plot_dissipation_sweep": ("_plot", "plot_dissipation_sweep"),
    "plot_gear_dynamics": ("_plot", "plot_gear_dynamics"),
    "plot_load_classes": ("_plot", "plot_load_classes"),
    "plot_mesh_stiffness": ("_plot", "plot_mesh_stiffness"),
    "plot_particle_bed": ("_plot", "plot_particle_bed"),
    "plot_particle_snapshots": ("_plot", "plot_particle_snapshots"),
    "plot_search": ("_plot", "plot_search"),
    "plot_sweep_table": ("_plot", "plot_sweep_table"),
    "read_sweep_csv": ("_plot", "read_sweep_csv"),
    "sweep_optimum": ("_plot", "sweep_optimum"),
    "particle_count": ("_packing", "particle_count"),
    "random_packing": ("_packing", "random_packing"),
    "LOAD_CLASSES": ("_torsional", "LOAD_CLASSES"),
    "TorsionalParams": ("_torsional", "TorsionalParams"),
    "TorsionalSolution": ("_torsional", "TorsionalSolution"),
    "load_torque": ("_torsional", "load_torque"),
    "torsional_preset": ("_torsional", "preset"),
    "solve_torsional": ("_torsional", "solve_torsional"),
    "steady_metrics": ("_torsional", "steady_metrics"),
    "SimulationResult": ("_simulate", "SimulationResult"),
    "allocate_pairs": ("_simulate", "allocate_pairs"),
    "build": ("_simulate", "build"),
    "shared_step": ("_simulate", "shared_step"),
    "simulate": ("_simulate", "simulate"),
    "Stationarity": ("_steady", "Stationarity"),
    "per_cycle_series": ("_steady", "per_cycle_series"),
    "stationarity": ("_steady", "stationarity"),
}

__all__ = sorted(_EXPORTS)
__version__ = "0.1.0"


def __getattr__(name):
    try:
        mod, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'gearpd_jax' has no attribute {name!r}") from None
    import importlib  # noqa: PLC0415

    value = getattr(importlib.import_module(f".{mod}", __name__), attr)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
