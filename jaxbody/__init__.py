"""jaxbody: reshape 3D human bodies from a few anthropometric measurements, in JAX.

The pipeline, one module per step:
``dataset`` / ``synth`` / ``spring`` (data) -> ``measure`` (the 19 measurements)
-> ``deformation`` -> ``selector`` / ``mapping`` -> ``imputer`` -> ``reshape``.
"""

from jaxbody.dataset import BodyDataset, load_dataset
from jaxbody.imputer import Imputer
from jaxbody.measure import LENGTH_NAMES, MEASUREMENT_NAMES, MeasurementDefinition, load_definition, measure
from jaxbody.model import BodyModel, load_model

__all__ = [
    "BodyDataset",
    "load_dataset",
    "MEASUREMENT_NAMES",
    "LENGTH_NAMES",
    "MeasurementDefinition",
    "load_definition",
    "measure",
    "Imputer",
    "BodyModel",
    "load_model",
]
__version__ = "0.1.0"
