"""The online stage: what runs per request, on a trained model (:class:`jaxbody.model.BodyModel`).

:func:`~jaxbody.online.prepare.prepare` checks a request and fills what is
missing with the model's Imputer (the path every entry point takes);
:func:`reshape` (:mod:`.reshape`) turns it into a body through the
jit-compiled core of :mod:`.maps` (measured from its features,
:mod:`.basis_measure`), or exactly (:mod:`.exact`); :func:`refine`
(:mod:`.refine`, Optimistix) moves a body until its own measurements match the request.
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "features_of": ".maps",
    "reshape_vertices": ".maps",
    "RefineResult": ".refine",
    "refine": ".refine",
    "Body": ".reshape",
    "reshape": ".reshape",
    "prepare": ".prepare",
    "Prepared": ".prepare",
    "exact_vertices": ".exact",
    "ExactResult": ".exact",
})
