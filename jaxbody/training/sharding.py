"""Spreading the facet axis over all JAX devices.

Per-facet work (RFE, mapping fits) is independent across facets, so arrays
with a leading facet axis are padded to a multiple of the device count and
sharded along it; jit then runs each device's facets in parallel.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["shard_facets", "n_devices"]


def n_devices() -> int:
    return len(jax.devices())


def shard_facets(*arrays):
    """Pad each (F, ...) array along axis 0 to a multiple of the device count and shard it.

    Returns (sharded arrays..., F). With one device the arrays are only moved.
    """
    devices = jax.devices()
    f = arrays[0].shape[0]
    pad = (-f) % len(devices)
    mesh = Mesh(np.array(devices), ("facets",))
    out = []
    for a in arrays:
        a = np.asarray(a)
        if pad:
            a = np.concatenate([a, np.repeat(a[-1:], pad, axis=0)])
        spec = PartitionSpec("facets", *([None] * (a.ndim - 1)))
        out.append(jax.device_put(a, NamedSharding(mesh, spec)))
    return (*out, f)
