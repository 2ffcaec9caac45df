"""Batches solved in fixed-size chunks: any batch size reuses a handful of compiled shapes.

A jit-compiled solve compiles once per input shape (seconds for exact mode),
so a batch is cut into CHUNK requests at a time and a short chunk padded with
copies of its last request (their answers dropped): one person alone, 2 to
MIN_BATCH, then powers of two up to CHUNK. Slicing, padding and joining
happen on the host in numpy, which compiles nothing.
"""

from __future__ import annotations

import jax
import numpy as np

__all__ = ["in_chunks", "replace_rows", "padded_size", "CHUNK", "MIN_BATCH"]

CHUNK = 256  # requests solved together (memory: a few meshes each)
MIN_BATCH = 8  # the smallest padded batch of more than one request (2 to 8 requests share one compiled shape)


def padded_size(n: int) -> int:
    """The compiled batch size that holds n requests: 1, MIN_BATCH, the power of two at or above n, or CHUNK, so
    that any batch size reuses one of a handful of compiled shapes (a new shape compiles for seconds)."""
    if n <= 1:
        return 1  # one person alone: the latency that matters most
    return CHUNK if n >= CHUNK else max(MIN_BATCH, 1 << (n - 1).bit_length())


def in_chunks(solve, *batched):
    """``solve(*chunk)`` over CHUNK requests at a time (each holds a few meshes in flight), joined; the last chunk
    padded with copies of its last request (their answers are dropped), so any batch size reuses a few shapes.
    Inputs and outputs are numpy: slicing and joining on the host compiles nothing."""
    parts, n = [], len(jax.tree_util.tree_leaves(batched[0])[0])
    for i in range(0, n, CHUNK):
        chunk = jax.tree_util.tree_map(lambda a: a[i:i + CHUNK], batched)
        size = len(jax.tree_util.tree_leaves(chunk[0])[0])
        pad = padded_size(size) - size
        chunk = jax.tree_util.tree_map(lambda a: np.concatenate([a, np.repeat(a[-1:], pad, 0)]), chunk)
        parts.append(jax.tree_util.tree_map(lambda a: np.asarray(a)[:size], solve(*chunk)))
    return jax.tree_util.tree_map(lambda *a: np.concatenate(a), *parts)


def replace_rows(out, rows, new):
    """``out`` with its rows ``rows`` replaced by ``new`` (numpy pytrees)."""
    def put(a, b):
        a = a.copy()
        a[rows] = b
        return a
    return jax.tree_util.tree_map(put, out, new)
