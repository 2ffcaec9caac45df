"""The inverse mode: measurements and a complete body from a scan or a partial mesh.

A scan (:mod:`.scan`: checked, thinned evenly, stood up) is fitted by
:func:`fit_scan` (:mod:`.fit`, Optimistix Levenberg-Marquardt in an ICP loop
over pose, the 19 features, the population's residual modes and the arms'
rotations, moving the body of :mod:`.body`), conformed to the scan surface
(:mod:`.conform`) and measured, with a per-measurement uncertainty
(:mod:`.uncertainty`).
"""

from jaxbody.inverse.conform import conform
from jaxbody.inverse.fit import ScanFit, fit_scan
from jaxbody.inverse.scan import ScanError, check_scan, even_subsample, upright_rotations

__all__ = ["fit_scan", "ScanFit", "ScanError", "check_scan", "even_subsample", "upright_rotations", "conform"]
