"""gearpd-jax: a differentiable DEM simulator for particle dampers in a rotating gear's holes.

All quantities are SI unless a name says otherwise. The names below load on first use, so that
``import gearpd_jax`` (and ``gearpd --help``) imports no JAX; importing the package changes no
global JAX setting. ``precision=64`` (the default of :class:`SimulationConfig`) needs JAX's
float64 mode: call :func:`setup_jax` (float64 and the XLA:CPU flag the engine was measured with)
or ``jax.config.update("jax_enable_x64", True)`` before any array is made; the ``gearpd``
command does it for you, and otherwise :func:`simulate` says so and stops.

The front door:

* :class:`SimulationConfig`, :func:`simulate`, :class:`SimulationResult` — run a case;
  :func:`shared_step` — one time step and pair-list cadence for a set of cases;
* :func:`build`, :func:`allocate_pairs`, :func:`initial_state`, :func:`run_blocks`,
  :func:`step`, :func:`energies` — the pure functional core (jit / grad / vmap);
  :func:`resolve_backend` — which engine runs a rollout (native C++ on the CPU, or pure JAX);
* :class:`Model`, :class:`State`, :class:`Material`, :class:`Cavity`, :class:`CarrierParams`;
* contact laws :class:`HertzMindlin`, :class:`LinearSpringDashpot`,
  :class:`TabulatedSpringDashpot` (the paper's Table 4); excitations :class:`ConstantSpeed`,
  :class:`SineShaker` (and :class:`AbstractExcitation` for one's own);
* :func:`run_cases`, :func:`read_cases` — many cases, resumable;
  :func:`stationarity` — the steady-state test every dissipation figure passes;
* :func:`write_outputs` — result.json, energy.csv, VTK snapshots.

Namespaces: :mod:`~gearpd_jax.gear` (gear pair, mesh stiffness, torsional model, the mesh as
excitation, the carrier's fits), :mod:`~gearpd_jax.design` (objective, estimators, batches,
sweeps, tables), :mod:`~gearpd_jax.plot` (figures), :mod:`~gearpd_jax.dem` (the JAX
specification) and :mod:`~gearpd_jax.engine` (the native CPU backend).
"""

from gearpd_jax._lazy import attach

__version__ = "0.1.0"

__getattr__, __dir__, __all__ = attach(__name__, {
    "SimulationConfig": "config",
    "simulate": "simulation", "SimulationResult": "simulation", "build": "simulation",
    "allocate_pairs": "simulation", "shared_step": "simulation",
    "initial_state": "rollout", "run_blocks": "rollout", "step": "rollout",
    "resolve_backend": "rollout",
    "energies": "dem.integrate", "State": "dem.integrate", "Model": "dem.model",
    "Material": "dem.materials", "Cavity": "dem.cavity", "CarrierParams": "dem.carrier",
    "HertzMindlin": "dem.contact", "LinearSpringDashpot": "dem.contact",
    "TabulatedSpringDashpot": "dem.contact",
    "AbstractExcitation": "dem.excitation", "ConstantSpeed": "dem.excitation",
    "SineShaker": "dem.excitation",
    "run_cases": "design.cases", "read_cases": "design.cases",
    "stationarity": "steady",
    "write_outputs": "write",
    "setup_jax": "xla_flags",
    "gear": "gear:", "design": "design:", "plot": "plot:", "dem": "dem:", "engine": "engine:",
})
