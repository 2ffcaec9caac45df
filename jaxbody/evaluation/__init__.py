"""Evaluation: the paper's experiments on trained models, their figures and the report.

:mod:`.experiments` computes (Table 2, locality, measurement-exact
refinement), :mod:`.figures` draws with the offscreen renderer of
:mod:`.render`, and :mod:`.report` runs it all into ``docs/results.md``
(``python benchmarks/evaluate.py``).
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "locality": ".experiments",
    "rebuild": ".experiments",
    "refinement_study": ".experiments",
    "table2": ".experiments",
    "test_split": ".experiments",
    "vertex_errors": ".experiments",
    "contact_sheet": ".render",
    "render": ".render",
    "run_evaluation": ".report",
})
