"""The errors jaxbody raises on purpose, beside the built-in ones.

Every iterative solve in jaxbody (the vertex CG, the collapse, conforming, the
Imputer's chained equations, the Optimistix refinements and scan fits) checks
its own true residual or result code. When it stops short it raises
:class:`ConvergenceError`, which carries the residual it reached; a solve
called with ``throw=False`` instead returns that residual (or a
``converged`` flag) for the caller to judge. Bad input raises ``ValueError``
(or ``FileNotFoundError`` for a missing file) with a message that says what
was wrong and how to fix it. The command line turns each of these into one
line on stderr and a non-zero exit.
"""

from __future__ import annotations

__all__ = ["ConvergenceError", "FileFormatError", "ScanError", "PlausibilityWarning"]


class ConvergenceError(RuntimeError):
    """An iterative solve stopped before reaching its tolerance.

    Attributes:
        solve: which solve ("vertex solve", "collapse", "conform", "imputer",
            "refine", "fit_scan").
        residual: what it reached, in the solve's own measure (named in the message).
        tolerance: the bound the solve's convergence test put on that residual; None when
            the test is on something else (an optimizer's own step criterion, named in the
            message).
    """

    def __init__(self, solve: str, residual: float, tolerance: float | None, detail: str = ""):
        self.solve, self.residual = solve, float(residual)
        self.tolerance = None if tolerance is None else float(tolerance)
        message = f"the {solve} did not converge: residual {self.residual:.3g}"
        if self.tolerance is not None:  # None: the solve's own test is not on this residual (detail says which)
            message += f" against a tolerance of {self.tolerance:.3g}"
        super().__init__(message + (f" ({detail})" if detail else ""))

    def __reduce__(self):  # picklable (Ray and multiprocessing send errors across processes)
        return type(self), (self.solve, self.residual, self.tolerance)


class FileFormatError(ValueError):
    """A jaxbody file (dataset, model, measurement definition) that cannot be used as it is.

    Raised the same way for a truncated or corrupt file, a file of another kind
    or format version, and one whose contents do not match its checksum; the
    message names the file, what is wrong and how to get a good one.
    """


class ScanError(ValueError):
    """The scan cannot be fitted: empty, degenerate, of the wrong scale, or not a body the model can fit.

    (A fit that runs out of steps is a :class:`ConvergenceError`.)
    """


class PlausibilityWarning(UserWarning):
    """A request far outside the population, answered anyway (:mod:`jaxbody.measurements.plausibility`)."""
