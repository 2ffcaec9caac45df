"""Measurements, the second stage: what the 19 numbers of Table 1 are on a mesh, and how to read them.

:mod:`.names` fixes their order; a :class:`MeasurementDefinition`
(:mod:`.definition`) places each one on a topology, from the shipped Anny
definition or the SPRING release's control points (:mod:`.control_points`,
loaded by :func:`load_definition`); :func:`measure` reads them off a body
(jit/vmap/grad-able), :mod:`.units` takes them in with units at the command
line, and :mod:`.features` turns them into the features every model is
affine in.
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "MeasurementDefinition": ".definition",
    "save_definition": ".definition",
    "load_definition": ".loading",
    "as_dict": ".measure",
    "measure": ".measure",
    "measure_batch": ".measure",
    "LENGTH_NAMES": ".names",
    "MEASUREMENT_NAMES": ".names",
})
