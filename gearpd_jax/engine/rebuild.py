"""The pair-list rebuild by the native cell list (``Rebuild`` in ``cc/``, CPU).

Same result as :func:`gearpd_jax.dem.pairs.rebuild` (every pair within the cutoff, histories
carried), but kept while the bed has barely moved (see :func:`rebuild_native`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from gearpd_jax.dem.pairs import PairState, skin_violated, travelled
from gearpd_jax.engine import build as _native

#: The native rebuild keeps the list while no (weighted) particle has travelled more than this
#: fraction of the skin since it was built (see :func:`rebuild_native`).
KEEP_FRACTION = 0.125


def rebuild_native(ps: PairState, pos, skin, cutoff, weights=None) -> tuple[PairState, Array, Array]:
    """:func:`rebuild` by the native cell list (CPU). Positions in any frame (only distances
    count). The jax-md state ``nbrs`` is left as it is (it is only read by :func:`rebuild`).

    Unlike :func:`rebuild` it is not forced: while no particle (of weight > 0) has travelled more
    than ``KEEP_FRACTION * skin`` since the list was built, the list is kept as it is (it still
    holds every pair that can touch during the next block unless a particle then covers more than
    3/8 of the skin, which the skin check reports as always) and the paths keep accumulating. The
    contacts are the same either way; a slow bed skips most rebuilds (the peer, LIGGGHTS, also
    rebuilds on displacement). The skin check and its re-run are unchanged."""
    p = ps.key.shape[0]
    pos = jax.lax.stop_gradient(pos)
    sd = jax.ShapeDtypeStruct
    keep = travelled(ps, weights) <= KEEP_FRACTION * skin
    call = jax.ffi.ffi_call(_native.target("Rebuild", pos.dtype), (sd((2, p), jnp.int32), sd((p,), jnp.int32),
                                   sd((p,), jnp.int32), sd((), bool)),
                            vmap_method="broadcast_all")
    idx, key, src, overflow = call(pos, ps.key.astype(jnp.int32), jnp.asarray(cutoff, pos.dtype), keep)
    found = src >= 0
    srcc = jnp.maximum(src, 0)
    xi = jnp.where(found[:, None], ps.xi[srcc], 0.0)
    touching = jnp.where(found, ps.touching[srcc], False)
    violated = skin_violated(ps, skin, weights)
    new = PairState(idx.astype(ps.idx.dtype), key.astype(ps.key.dtype), xi, touching, ps.nbrs,
                    jnp.where(keep, ps.path, jnp.zeros_like(ps.path)))
    return new, overflow, violated
