"""Measurements, the second stage: what the 19 numbers of Table 1 are on a mesh, and how to read them.

:mod:`.names` fixes their order; a :class:`MeasurementDefinition`
(:mod:`.definition`) places each one on a topology, from the shipped Anny
definition or the SPRING release's control points (:mod:`.control_points`,
loaded by :func:`load_definition`); :func:`measure` reads them off a body
(jit/vmap/grad-able), :mod:`.units` takes them in with units at the command
line, and :mod:`.features` turns them into the features every model is
affine in.
"""

from jaxbody.measurements.definition import MeasurementDefinition, save_definition
from jaxbody.measurements.loading import load_definition
from jaxbody.measurements.measure import as_dict, measure, measure_batch
from jaxbody.measurements.names import LENGTH_NAMES, MEASUREMENT_NAMES

__all__ = ["MEASUREMENT_NAMES", "LENGTH_NAMES", "MeasurementDefinition", "load_definition", "save_definition",
           "measure", "measure_batch", "as_dict"]
