"""The inverse mode: measurements and a complete body from a scan or a partial mesh.

A scan (:mod:`.scan`: checked, thinned evenly, stood up) is fitted by
:func:`fit_scan` (:mod:`.fit`, Optimistix Levenberg-Marquardt in an ICP loop
over placement, the 19 features, the population's residual modes and the turns
of the skeleton's shoulders, elbows, hips and knees, :mod:`.skeleton`, moving the
body of :mod:`.body`), conformed to the scan surface
(:mod:`.conform`) and measured, with a per-measurement uncertainty
(:mod:`.uncertainty`).
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "ScanError": "jaxbody.errors",
    "conform": ".conform",
    "ScanFit": ".fit",
    "fit_scan": ".fit",
    "check_scan": ".scan",
    "even_subsample": ".scan",
    "upright_rotations": ".scan",
})
