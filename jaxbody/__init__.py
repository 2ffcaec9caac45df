"""jaxbody: reshape 3D human bodies from a few anthropometric measurements, in JAX.

The pipeline, one sub-package per stage:

- :mod:`jaxbody.data`: body populations (Anny synthesis, SPRING folders), mesh
  files and jaxbody's one checksummed container format;
- :mod:`jaxbody.measurements`: the 19 measurements of Table 1 on a mesh;
- :mod:`jaxbody.deformation`: deformation gradients and the vertex solve;
- :mod:`jaxbody.training` (offline): the Selector (RFE), per-facet maps, the
  SPRING and global baselines, the collapsed bases, residual modes;
- :mod:`jaxbody.model`: the model file between the two stages;
- :mod:`jaxbody.online`: the model, the MICE Imputer, reshape, refinement;
- :mod:`jaxbody.inverse`: measurements from a scan or partial mesh;
- :mod:`jaxbody.evaluation`: the paper's experiments; :mod:`jaxbody.app`, the
  browser app; :mod:`jaxbody.cli`, the ``jaxbody`` command.

Conventions: metres inside meshes, mm and kg at the measurement API; float32
by default and float64 only inside the solves named in :mod:`jaxbody.precision`;
every iterative solve raises :class:`ConvergenceError` when it falls short
(:mod:`jaxbody.errors`). ``docs/design.md`` has the picture.
"""

from jaxbody.data.dataset import BodyDataset, load_dataset
from jaxbody.data.mesh_io import read_mesh, write_mesh
from jaxbody.data.spring import load_spring_folder
from jaxbody.data.synth import synthesize
from jaxbody.errors import ConvergenceError, FileFormatError
from jaxbody.inverse.fit import ScanFit, fit_scan
from jaxbody.inverse.scan import ScanError
from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.loading import load_definition
from jaxbody.measurements.measure import measure, measure_batch
from jaxbody.measurements.names import LENGTH_NAMES, MEASUREMENT_NAMES
from jaxbody.model.file import load_model, save_model
from jaxbody.online.body_model import BodyModel
from jaxbody.online.imputer import Imputer
from jaxbody.online.refine import refine
from jaxbody.online.reshape import Body, reshape
from jaxbody.training.pipeline import train, train_from_config

__all__ = [
    "MEASUREMENT_NAMES",
    "LENGTH_NAMES",
    "BodyDataset",
    "load_dataset",
    "synthesize",
    "load_spring_folder",
    "read_mesh",
    "write_mesh",
    "MeasurementDefinition",
    "load_definition",
    "measure",
    "measure_batch",
    "train",
    "train_from_config",
    "BodyModel",
    "load_model",
    "save_model",
    "Imputer",
    "reshape",
    "Body",
    "refine",
    "fit_scan",
    "ScanFit",
    "ScanError",
    "ConvergenceError",
    "FileFormatError",
]
__version__ = "0.2.0"
