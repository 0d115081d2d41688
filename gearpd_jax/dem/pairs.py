"""Particle pair list: jax-md's cell-list neighbour list, rebuilt on a fixed cadence (the native
rebuild skips a rebuild while the list is still complete, see :func:`rebuild_native`).

The list is a half list (each pair once, ``i < j``, padding index N) of fixed capacity P from
``jax_md.partition.neighbor_list(format=OrderedSparse)``, kept sorted by the key ``i(N+1)+j``.
Tangential spring histories live per pair slot and are carried across a rebuild by looking the
new keys up in the old (sorted) ones.

No silent loss:
* capacity overflow (jax-md's ``did_buffer_overflow``, pair or cell buffers) sets a sticky flag;
  the driver re-runs the chunk with a larger capacity;
* the list holds every pair within ``2 r_max + skin``; it stays complete while no particle has
  travelled more than ``skin / 2`` since the rebuild. Each step adds every particle's path
  length ``|v| dt``; a rebuild that finds a path over ``skin / 2`` sets the skin-violation flag
  and the driver re-runs the chunk with a shorter cadence.

jax-md is imported lazily (it takes seconds), only when a pair list is built.

With the native kernel (:mod:`gearpd_jax.engine.build`) rollouts rebuild with :func:`rebuild_native`
instead: the same list (every pair closer than the cutoff, same order, same capacity, same
overflow and skin flags) from a C++ cell list, ~50–100× cheaper than jax-md's ``update`` plus the
sort on XLA:CPU (measured at N = 3 037: 13.6 ms + 5.3 ms per rebuild). jax-md still sizes every
list (``allocate``) and serves the pure-JAX path.
"""

from __future__ import annotations

import functools
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array


class PairState(eqx.Module):
    """Pair slots (capacity P): indices (2, P), sort keys (P,), histories (P, 3), touching (P,).

    Also the jax-md ``NeighborList`` (cell list buffers, static capacity) and, per particle,
    the reference positions of the last rebuild (N, 3) and the path lengths since (N,).
    """

    idx: Array
    key: Array
    xi: Array
    touching: Array
    nbrs: Any
    path: Array


@functools.lru_cache(maxsize=32)
def neighbor_fn(box: tuple, cutoff: float, capacity_multiplier: float):
    """The jax-md neighbour-list function for a box (m) enclosing the hole (cached)."""
    from jax_md import partition, space

    disp, _ = space.free()
    return partition.neighbor_list(
        disp,
        jnp.asarray(box),
        cutoff,
        dr_threshold=0.0,
        format=partition.OrderedSparse,
        capacity_multiplier=capacity_multiplier,
    )


def _sorted_pairs(idx, n):
    i = jnp.minimum(idx[0], idx[1])
    j = jnp.maximum(idx[0], idx[1])
    valid = j < n
    pad = n * (n + 1) + n
    key = jnp.where(valid, i * (n + 1) + j, pad)
    order = jnp.argsort(key)
    key = key[order]
    idx = jnp.where(valid[order][None, :], jnp.stack([i[order], j[order]]), n)
    return idx, key


def _carry_history(old: PairState, key):
    pos = jnp.clip(jnp.searchsorted(old.key, key), 0, old.key.shape[0] - 1)
    found = old.key[pos] == key
    xi = jnp.where(found[:, None], old.xi[pos], 0.0)
    touching = jnp.where(found, old.touching[pos], False)
    return xi, touching


_CELL_FNS: dict = {}


def _canonical(nbrs, key):
    """The same static cell-list functions for equal settings.

    jax-md builds new ``cell_list_fn`` closures at every ``allocate``; as static PyTree data they
    compare by identity, so every allocation would recompile every jitted rollout (measured: each
    design point and each speed of a batch recompiled). Closures made from equal settings are
    interchangeable, so the first one made for a setting is reused.
    """
    key = key + (nbrs.cell_list_capacity, nbrs.max_occupancy, nbrs.cell_size)
    fns = _CELL_FNS.setdefault(key, nbrs.cell_list_fn)
    return nbrs.set(cell_list_fn=fns)


def allocate(shifted_pos, box, cutoff, capacity_multiplier=1.25, extra_capacity=0,
             old: PairState | None = None) -> PairState:
    """Host-side allocation (not jittable: it sets the capacity). Carries ``old`` histories."""
    n = shifted_pos.shape[0]
    settings = (tuple(float(b) for b in box), float(cutoff), float(capacity_multiplier))
    nf = neighbor_fn(*settings)
    nbrs = nf.allocate(jax.lax.stop_gradient(shifted_pos), extra_capacity=int(extra_capacity))
    nbrs = _canonical(nbrs, settings)
    idx, key = _sorted_pairs(nbrs.idx, n)
    p = idx.shape[1]
    dtype = shifted_pos.dtype
    if old is None:
        xi = jnp.zeros((p, 3), dtype)
        touching = jnp.zeros((p,), bool)
    else:
        xi, touching = _carry_history(old, key)
    return PairState(idx, key, xi, touching, nbrs, jnp.zeros((n,), dtype))


def skin_violated(ps: PairState, skin, weights=None):
    """Whether a particle travelled more than ``skin / 2`` since the last rebuild. With slot
    ``weights`` (the design relaxation) slots of weight 0 are not checked: every force they exert
    and every ledger term they enter is multiplied by their weight, so a contact of theirs that
    the list misses changes nothing (measured: such a ghost, shoved by whole spheres it cannot
    push back, reached 3 m/s and tripped the check in a settled 4.7 mm bed)."""
    return travelled(ps, weights) > 0.5 * skin


def travelled(ps: PairState, weights=None):
    """The longest path since the last rebuild over the particles the skin check watches."""
    path = ps.path if weights is None else jnp.where(weights > 0, ps.path, 0.0)
    return jnp.max(path, initial=0.0)


def rebuild(ps: PairState, shifted_pos, skin, weights=None) -> tuple[PairState, Array, Array]:
    """Rebuild inside jit (forced, whatever the displacement). Returns (state, overflow, violated)."""
    n = shifted_pos.shape[0]
    pos = jax.lax.stop_gradient(shifted_pos)
    # jax-md rebuilds when a particle moved more than dr_threshold/2 = 0 from the reference:
    # offsetting the reference forces the rebuild even if nothing moved.
    nbrs = ps.nbrs.set(reference_position=pos + 1.0)
    nbrs = nbrs.update(pos)
    idx, key = _sorted_pairs(nbrs.idx, n)
    xi, touching = _carry_history(ps, key)
    violated = skin_violated(ps, skin, weights)
    new = PairState(idx, key, xi, touching, nbrs, jnp.zeros_like(ps.path))
    return new, nbrs.did_buffer_overflow.astype(bool), violated
