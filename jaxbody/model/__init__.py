"""The model file, between the offline and the online stage: a trained model saved, checked and loaded.

:func:`save_model` writes what :mod:`jaxbody.training` made, :func:`load_model`
reads it back (the default models from the cache, ``~/.cache/jaxbody``), and
every way a file can be wrong is one :class:`jaxbody.errors.FileFormatError`.
"""

from jaxbody.model.file import cache_dir, default_model_path, load_model, read_model, save_model

__all__ = ["save_model", "read_model", "load_model", "cache_dir", "default_model_path"]
