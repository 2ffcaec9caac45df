"""The online stage: what runs per request, on a trained model.

A :class:`BodyModel` (:mod:`.body_model`) holds a trained model for one sex;
its :class:`Imputer` (:mod:`.imputer`, MICE in JAX) fills the measurements a
user did not give; :func:`reshape` (:mod:`.reshape`) turns them into a body
through the jit-compiled core of :mod:`.maps`; :func:`refine` (:mod:`.refine`,
Optimistix) moves a body until its own measurements match the request.
"""

from jaxbody.online.body_model import BodyModel
from jaxbody.online.imputer import Imputer
from jaxbody.online.maps import METHODS, MethodMaps, features_of, reshape_vertices
from jaxbody.online.refine import RefineResult, refine
from jaxbody.online.reshape import Body, reshape

__all__ = ["BodyModel", "Imputer", "METHODS", "MethodMaps", "features_of", "reshape_vertices", "Body", "reshape",
           "refine", "RefineResult"]
