"""The interactive app (the paper's Fig. 2) in the browser, with viser: ``jaxbody app``.

:class:`BodyApp` (:mod:`.server`) serves the body in the centre, an input form
with prediction (MICE) and uncertainty, and the 19 sliders, each browser tab
with its own state.
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "BodyApp": ".server",
})
