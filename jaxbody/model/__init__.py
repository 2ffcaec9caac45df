"""The trained model, the artifact between the offline and the online stage: what it holds and its file.

A :class:`BodyModel` (:mod:`.body_model`) is everything a trained model
answers with: per method its maps (:mod:`.maps`) and measure basis
(:mod:`.measure_basis`), exact mode's body space (:mod:`.exact_space`), the
MICE :class:`Imputer` (:mod:`.imputer`) and the plausible range.
:func:`save_model` writes what :mod:`jaxbody.training` made, :func:`load_model`
reads it back (the default models from the cache, ``~/.cache/jaxbody``), and
every way a file can be wrong is one :class:`jaxbody.errors.FileFormatError`.
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "BodyModel": ".body_model",
    "cache_dir": ".file",
    "default_model_path": ".file",
    "shipped_model_path": ".file",
    "model_path": ".file",
    "load_model": ".file",
    "read_model": ".file",
    "save_model": ".file",
    "Imputation": ".imputer",
    "Imputer": ".imputer",
    "DEFAULT_METHOD": ".maps",
    "METHODS": ".maps",
    "MethodMaps": ".maps",
})
