"""The float64 policy, in one place.

jaxbody computes in float32: meshes, features, maps, measurements and every
online path. A few solves need more, because float32 stops short of their
answer; they, and only they, switch JAX to float64 for their own duration
with :func:`float64`:

- the Selector's per-facet regressions (:mod:`jaxbody.training.selector`):
  near ties between features are broken as an independent float64
  implementation (scikit-learn) breaks them;
- the vertex solve when asked for ``float64=True``
  (:mod:`jaxbody.deformation.vertex_solve`), which the offline collapse of the
  bases uses: float32 CG stalls near a relative residual of 1e-5;
- the Imputer's chained equations (:mod:`jaxbody.model.imputer`): highly
  collinear measurements make the sweeps contract slowly;
- conforming a fitted body to a scan (:mod:`jaxbody.inverse.conform`): its
  smoothness term is stiff next to the data term.

Whatever precision a function computes in, what it returns has one type and
dtype whatever the input's: a function of JAX arrays returns float32 JAX
arrays, an offline fitting function returns numpy arrays, and each says which
in its docstring.
"""

from __future__ import annotations

import contextlib

import jax
import numpy as np

__all__ = ["float64", "device_array"]


@contextlib.contextmanager
def float64():
    """Run the enclosed solve with JAX's 64-bit types enabled (and restore the setting after)."""
    with jax.enable_x64(True):
        yield


def device_array(x, dtype=None) -> jax.Array:
    """``x`` (a host array or number) on the default device, its dtype ``dtype`` (default its own), converted on
    the host; JAX dtype rules apply (float64 becomes float32 unless 64-bit types are on). A JAX array passes.

    ``jnp.asarray`` of a host array compiles a small program for each new shape in this JAX (about 15 ms: the
    twenty arrays of a model's load took 0.3 s); this is a plain transfer.
    """
    if isinstance(x, jax.Array):
        return x if dtype is None else x.astype(dtype)
    # A host copy first: on CPU device_put shares the numpy buffer, and the caller's array must not alias the model.
    return jax.device_put(np.array(x) if dtype is None else np.array(x, dtype))
