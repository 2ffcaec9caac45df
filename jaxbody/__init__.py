"""jaxbody: reshape 3D human bodies from a few anthropometric measurements, in JAX.

The pipeline, one module per step:
``dataset`` / ``synth`` / ``spring`` (data) -> ``measure`` (the 19 measurements)
-> ``deformation`` -> ``selector`` / ``mapping`` -> ``imputer`` -> ``reshape``.
"""

from jaxbody.dataset import BodyDataset, load_dataset
from jaxbody.measure import LENGTH_NAMES, MEASUREMENT_NAMES, MeasurementDefinition, load_definition, measure

__all__ = [
    "BodyDataset",
    "load_dataset",
    "MEASUREMENT_NAMES",
    "LENGTH_NAMES",
    "MeasurementDefinition",
    "load_definition",
    "measure",
]
__version__ = "0.1.0"
