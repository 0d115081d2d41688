"""The native backend: the rollout's contacts, rebuilds and blocks by the C++ kernel (CPU)."""

from __future__ import annotations

import equinox as eqx

from gearpd_jax.dem.integrate import Backend
from gearpd_jax.engine import contacts as _contacts
from gearpd_jax.engine import rebuild as _rebuild
from gearpd_jax.engine.block import TANGENTS, native_block


class NativeBackend(Backend):
    """The native kernel behind :class:`~gearpd_jax.dem.integrate.Backend`'s interface.

    Attributes:
        tangent: how a block is differentiated: ``"reference"`` (the jvp of the pure-JAX
            steps: forward and reverse mode, ~80× a native forward run) or ``"native"`` (forward
            mode only: the block on dual numbers in C++, the value and all of ``jacfwd``'s
            directions in one pass, ~1.5 forward runs for one direction and ~2 for three;
            ``jax.grad`` / ``vjp`` then fail, JAX cannot transpose an FFI call).
    """

    tangent: str = eqx.field(static=True, default="reference")
    name = "native"

    def __check_init__(self):
        if self.tangent not in TANGENTS:
            raise ValueError(f"tangent: expected one of {', '.join(map(repr, TANGENTS))}, "
                             f"got {self.tangent!r}")

    def contacts(self, model, pos, vel, angvel, idx, xi, touching, wall_xi, wall_touching):
        return _contacts.contacts(model, pos, vel, angvel, idx, xi, touching, wall_xi,
                                  wall_touching)

    def rebuild(self, model, s):
        return _rebuild.rebuild_native(s.pairs, s.pos, model.skin, model.cutoff, model.occupancy)

    def block(self, model, s):
        return native_block(self.tangent, model, s)
