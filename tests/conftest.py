import os

# In-process CLI tests must not write a persistent compilation cache into the user's home.
os.environ.setdefault("GEARPD_NO_CACHE", "1")

from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag, before JAX starts (as the command line does)

import jax  # noqa: E402
import pytest  # noqa: E402

assert jax.config.jax_enable_x64


@pytest.fixture
def no_run(monkeypatch):
    """Any simulation, sweep or search fails the test: the command had to stop before it."""
    import optimize._search
    from gearpd_jax import simulation as _simulate
    from gearpd_jax.design import sweeps as _sweep

    def boom(*a, **k):
        raise AssertionError("a run started although its input or output was bad")

    monkeypatch.setattr(_simulate, "simulate", boom)
    monkeypatch.setattr(_sweep, "_sweep", boom)
    monkeypatch.setattr(optimize._search, "search", boom)


@pytest.fixture(autouse=True)
def _close_figures():
    """Each test's figures are closed after it (matplotlib warns past 20 open ones)."""
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
