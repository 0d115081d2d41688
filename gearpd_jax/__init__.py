"""gearpd-jax: a differentiable DEM simulator for particle dampers in a rotating gear's holes.

Importing the package enables JAX's float64 mode (``jax_enable_x64``): verification runs in
double precision by default; pass ``precision=32`` in a :class:`SimulationConfig` for float32.
It also appends one XLA:CPU flag to ``XLA_FLAGS`` (measured faster; opt out with
``GEARPD_KEEP_XLA_FLAGS=1``, see :mod:`gearpd_jax._xla_flags`).

Public API (all SI units unless a name says otherwise):

* :class:`SimulationConfig`, :func:`simulate`, :class:`SimulationResult` — run a case;
  :func:`shared_step` — one time step and pair-list cadence for a set of cases, so that they
  share one compiled program;
* :func:`build`, :func:`allocate_pairs`, :func:`initial_state`, :func:`run_blocks`,
  :func:`step` — the pure functional core (jit / grad / vmap);
* :class:`Model`, :class:`State`, :class:`Material`, :class:`Cavity`, :class:`CarrierParams`;
* contact laws :class:`HertzMindlin`, :class:`LinearSpringDashpot`;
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
  JSON-lines file, resumable) and :func:`read_cases`;
* outputs: :func:`write_outputs` (result.json, energy.csv, VTK snapshots),
  :func:`write_vtk` (one legacy-VTK particle snapshot for ParaView).
"""

from . import _xla_flags

_xla_flags.configure()  # before JAX starts its CPU backend; see gearpd_jax/_xla_flags.py

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

from ._carrier import CarrierParams as CarrierParams  # noqa: E402
from ._cases import read_cases as read_cases, run_cases as run_cases  # noqa: E402
from ._cavity import Cavity as Cavity  # noqa: E402
from ._config import SimulationConfig as SimulationConfig  # noqa: E402
from ._contact import (  # noqa: E402
    AbstractContactLaw as AbstractContactLaw,
    HertzMindlin as HertzMindlin,
    LinearSpringDashpot as LinearSpringDashpot,
)
from ._carrier_params import (  # noqa: E402
    carrier_params_at as carrier_params_at,
    equivalent_mass as equivalent_mass,
    mass_eq10 as mass_eq10,
    mass_from_frequencies as mass_from_frequencies,
    mass_table5 as mass_table5,
    stiffness_from_frequency as stiffness_from_frequency,
)
from ._excitation import (  # noqa: E402
    AbstractExcitation as AbstractExcitation,
    ConstantSpeed as ConstantSpeed,
    Kinematics as Kinematics,
    SineShaker as SineShaker,
)
from ._gear import GearPair as GearPair  # noqa: E402
from ._gear_excitation import (  # noqa: E402
    GearExcitation as GearExcitation,
    make_gear_excitation as make_gear_excitation,
)
from ._integrate import (  # noqa: E402
    State as State,
    energies as energies,
    initial_state as initial_state,
    run_blocks as run_blocks,
    step as step,
)
from ._materials import (  # noqa: E402
    Material as Material,
    damping_beta as damping_beta,
    hertz_contact_time as hertz_contact_time,
    hertz_peak_force as hertz_peak_force,
    hertz_peak_overlap as hertz_peak_overlap,
)
from ._mesh_stiffness import (  # noqa: E402
    iso_stiffness as iso_stiffness,
    mean_mesh_stiffness as mean_mesh_stiffness,
    mesh_stiffness as mesh_stiffness,
)
from ._model import Model as Model  # noqa: E402
from ._io import (  # noqa: E402
    write_outputs as write_outputs,
    write_vtk as write_vtk,
)
from ._plot import (  # noqa: E402
    aggregate as aggregate,
    plot_carrier_params as plot_carrier_params,
    plot_collision_counts as plot_collision_counts,
    plot_damping_effect as plot_damping_effect,
    plot_dissipation_history as plot_dissipation_history,
    plot_design_map as plot_design_map,
    plot_dissipation_split as plot_dissipation_split,
    plot_dissipation_sweep as plot_dissipation_sweep,
    plot_gear_dynamics as plot_gear_dynamics,
    plot_load_classes as plot_load_classes,
    plot_mesh_stiffness as plot_mesh_stiffness,
    plot_particle_bed as plot_particle_bed,
    plot_particle_snapshots as plot_particle_snapshots,
    plot_search as plot_search,
    plot_sweep_table as plot_sweep_table,
    read_sweep_csv as read_sweep_csv,
    sweep_optimum as sweep_optimum,
)
from ._packing import particle_count as particle_count, random_packing as random_packing  # noqa: E402
from ._torsional import (  # noqa: E402
    LOAD_CLASSES as LOAD_CLASSES,
    TorsionalParams as TorsionalParams,
    TorsionalSolution as TorsionalSolution,
    load_torque as load_torque,
    preset as torsional_preset,  # noqa: F401 (public alias)
    solve_torsional as solve_torsional,
    steady_metrics as steady_metrics,
)
from ._simulate import (  # noqa: E402
    SimulationResult as SimulationResult,
    allocate_pairs as allocate_pairs,
    build as build,
    shared_step as shared_step,
    simulate as simulate,
)
from ._steady import (  # noqa: E402
    Stationarity as Stationarity,
    per_cycle_series as per_cycle_series,
    stationarity as stationarity,
)

__version__ = "0.1.0"
