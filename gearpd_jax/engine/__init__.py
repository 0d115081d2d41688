"""The native CPU backend: the DEM's hot loops in C++ behind XLA FFI calls.

:mod:`.layout` (the one table of the Python/C++ contract, from which the build generates the C++
header), :mod:`.build` (compile, cache, load, register; kernel selection), :mod:`.contacts` (all
contacts of one instant), :mod:`.rebuild` (the cell-list pair rebuild), :mod:`.block` (a block of
velocity-Verlet steps and its dual-number tangent) and :mod:`.backend` (all three behind the
rollout's :class:`~gearpd_jax.dem.integrate.Backend` interface). Its specification is
:mod:`gearpd_jax.dem`; the tests compare the two on every output.
"""
