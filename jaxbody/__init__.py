"""jaxbody: reshape 3D human bodies from a few anthropometric measurements, in JAX.

The pipeline, one sub-package per stage:

- :mod:`jaxbody.data`: body populations (Anny synthesis, SPRING folders), mesh
  files and jaxbody's one checksummed container format;
- :mod:`jaxbody.measurements`: the 19 measurements of Table 1 on a mesh;
- :mod:`jaxbody.deformation`: deformation gradients and the vertex solve;
- :mod:`jaxbody.training` (offline): the Selector (RFE), per-facet maps, the
  SPRING and global baselines, the collapsed bases, residual modes;
- :mod:`jaxbody.model`: the trained model, the artifact between the two
  stages (:class:`BodyModel`, its method maps, the MICE :class:`Imputer`)
  and its file;
- :mod:`jaxbody.online`: reshape, exact mode, refinement;
- :mod:`jaxbody.inverse`: measurements from a scan or partial mesh;
- :mod:`jaxbody.evaluation`: the paper's experiments; :mod:`jaxbody.app`, the
  browser app; :mod:`jaxbody.cli`, the ``jaxbody`` command.

Conventions: metres inside meshes, mm and kg at the measurement API; float32
by default and float64 only inside the solves named in :mod:`jaxbody.precision`;
every iterative solve raises :class:`ConvergenceError` when it falls short
(:mod:`jaxbody.errors`). ``docs/design.md`` has the picture.

The names below are imported when first used, so ``import jaxbody`` (and the
``jaxbody`` command's ``--help``) does not pay for JAX and Anny up front.
"""

from __future__ import annotations

import importlib
from importlib import metadata

#: public name -> the module that defines it
_EXPORTS = {
    "MEASUREMENT_NAMES": "jaxbody.measurements.names",
    "LENGTH_NAMES": "jaxbody.measurements.names",
    "BodyDataset": "jaxbody.data.dataset",
    "load_dataset": "jaxbody.data.dataset",
    "synthesize": "jaxbody.data.synth",
    "load_spring_folder": "jaxbody.data.spring",
    "load_mesh": "jaxbody.data.mesh_io",
    "save_mesh": "jaxbody.data.mesh_io",
    "MeasurementDefinition": "jaxbody.measurements.definition",
    "load_definition": "jaxbody.measurements.loading",
    "save_definition": "jaxbody.measurements.definition",
    "measure": "jaxbody.measurements.measure",
    "measure_batch": "jaxbody.measurements.measure",
    "train": "jaxbody.training.pipeline",
    "train_from_config": "jaxbody.training.pipeline",
    "BodyModel": "jaxbody.model.body_model",
    "load_model": "jaxbody.model.file",
    "save_model": "jaxbody.model.file",
    "Imputer": "jaxbody.model.imputer",
    "Imputation": "jaxbody.model.imputer",
    "reshape": "jaxbody.online.reshape",
    "Body": "jaxbody.online.reshape",
    "ExactResult": "jaxbody.online.exact",
    "refine": "jaxbody.online.refine",
    "RefineResult": "jaxbody.online.refine",
    "fit_scan": "jaxbody.inverse.fit",
    "ScanFit": "jaxbody.inverse.fit",
    "ConvergenceError": "jaxbody.errors",
    "FileFormatError": "jaxbody.errors",
    "ScanError": "jaxbody.errors",
    "PlausibilityWarning": "jaxbody.errors",
}
#: old names, kept one release: calling them warns (DeprecationWarning) and does what the new ones do
_DEPRECATED = {"read_mesh": "jaxbody.data.mesh_io", "write_mesh": "jaxbody.data.mesh_io"}

#: the sub-packages and modules, reachable as attributes (``jaxbody.model.load_model``) like eager imports were
_SUBMODULES = ("data", "measurements", "deformation", "training", "model", "online", "inverse", "evaluation", "app",
               "batch", "cli", "errors", "precision")

__all__ = sorted(_EXPORTS) + ["__version__"]

try:
    __version__ = metadata.version("jaxbody")
except metadata.PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"jaxbody.{name}")
    elif name in _DEPRECATED:
        value = getattr(importlib.import_module(_DEPRECATED[name]), name)
    else:
        raise AttributeError(f"module 'jaxbody' has no attribute {name!r}")
    globals()[name] = value  # looked up once
    return value


def __dir__():
    return __all__
