"""The DEM specification in pure JAX: the physics every backend is tested against.

One module per concept: :mod:`.smooth` (gradient-safe primitives), :mod:`.materials` (effective
properties, Hertz closed forms), :mod:`.contact` (contact laws), :mod:`.table4` (the paper's
tabulated coefficients), :mod:`.cavity` (the hole's walls), :mod:`.excitation` (the hole's
rigid-body motion), :mod:`.frame` (body accelerations in the hole frame), :mod:`.carrier` (the
equivalent carrier, Eq. 2), :mod:`.ledger` (energy bookkeeping), :mod:`.packing` (counts and
initial packings), :mod:`.pairs` (jax-md neighbour lists), :mod:`.forces` (all contact forces of
one instant), :mod:`.model` (the Model PyTree) and :mod:`.integrate` (velocity Verlet and the
scan over pair-list blocks). Nothing here imports :mod:`gearpd_jax.engine`.
"""

from gearpd_jax._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "Model": "model", "Material": "materials", "Cavity": "cavity", "CarrierParams": "carrier",
    "AbstractContactLaw": "contact", "HertzMindlin": "contact", "LinearSpringDashpot": "contact",
    "TabulatedSpringDashpot": "contact",
    "AbstractExcitation": "excitation", "ConstantSpeed": "excitation", "SineShaker": "excitation",
    "Kinematics": "excitation",
    "State": "integrate", "Forces": "integrate", "step": "integrate", "initial_state": "integrate",
    "run_blocks": "integrate", "energies": "integrate",
    "particle_count": "packing", "random_packing": "packing", "mixed_counts": "packing",
    "mixed_packing": "packing",
    "hertz_contact_time": "materials", "hertz_peak_overlap": "materials",
    "hertz_peak_force": "materials", "damping_beta": "materials",
})
