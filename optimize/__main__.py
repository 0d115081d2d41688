"""``python -m optimize``: the design search (see :mod:`optimize._cli`), with JAX set up as
``gearpd optimize`` sets it up (float64, the measured XLA:CPU flag)."""

import sys

from gearpd_jax.xla_flags import setup_jax

from ._cli import main

if __name__ == "__main__":
    setup_jax()  # before JAX makes its first array
    sys.exit(main())
