import os

# In-process CLI tests must not write a persistent compilation cache into the user's home.
os.environ.setdefault("GEARPD_NO_CACHE", "1")

import jax

jax.config.update("jax_enable_x64", True)
