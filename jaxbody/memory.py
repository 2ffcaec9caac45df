"""Large arrays with their memory committed up front.

The offline stage fills arrays of a gigabyte and more (the deformation
gradients of every training body). Filled page by page, a fresh array pays one
page fault per 4 kB; on the virtual machines this runs on that costs 2 to 3 s
a gigabyte, more than the arithmetic that fills it. :func:`committed_empty`
asks the kernel for all the pages in one call instead (Linux's
``MAP_POPULATE``: about a third of the time), and falls back to ``np.empty``
where that flag does not exist.
"""

from __future__ import annotations

import mmap

import numpy as np

__all__ = ["committed_empty"]

_POPULATE = getattr(mmap, "MAP_POPULATE", None)
_MIN_BYTES = 64 * 2**20  # below this, malloc's own reuse is as good


def committed_empty(shape: tuple[int, ...], dtype=np.float32) -> np.ndarray:
    """An uninitialized C-contiguous array whose pages are already mapped (``np.empty`` for small ones)."""
    dtype = np.dtype(dtype)
    size = int(np.prod(shape)) * dtype.itemsize
    if _POPULATE is None or size < _MIN_BYTES:
        return np.empty(shape, dtype)
    try:
        buffer = mmap.mmap(-1, size, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | _POPULATE)
    except OSError:  # no room for it all at once: let the pages come as they are touched
        return np.empty(shape, dtype)
    return np.frombuffer(buffer, dtype).reshape(shape)
