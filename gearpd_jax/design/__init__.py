"""The design problem: many cases, the design objective and its gradient estimators.

:mod:`.cases` (a grid of :func:`~gearpd_jax.simulate` runs, resumable), :mod:`.objective` (the
design relaxation and the ensemble objective), :mod:`.estimators` (gradient estimators of it),
:mod:`.batch` (one compiled batch over speeds × seeds × holes), :mod:`.lyapunov` (Lyapunov
exponents of the bed, Benettin's method), :mod:`.likelihood` (what a likelihood-ratio gradient
would cost: the score's variance from the direct force derivatives), :mod:`.sweeps` (resumable speed ×
diameter sweeps) and :mod:`.tables` (ensemble statistics and sweep tables).
"""

from gearpd_jax._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "run_cases": "cases", "read_cases": "cases", "ensemble_stats": "cases",
    "BOUNDS": "objective", "VARIABLES": "objective", "DesignSpec": "objective",
    "validate_design": "objective", "evaluate_design": "objective",
    "evaluate_to_target": "objective",
    "ESTIMATORS": "estimators", "GradientEstimate": "estimators",
    "estimate_gradient": "estimators",
    "evaluate_speeds": "batch", "prepare_speeds": "batch", "speed_settings": "batch",
    "sweep": "sweeps", "final_rows": "sweeps",
    "aggregate": "tables", "read_sweep_csv": "tables", "sweep_optimum": "tables",
    "lyapunov_spectrum": "lyapunov", "dem_lyapunov": "lyapunov", "kaplan_yorke": "lyapunov",
})
