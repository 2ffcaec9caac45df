"""Evaluation: the paper's experiments on trained models, their figures and the report.

:mod:`.experiments` computes (Table 2, locality, measurement-exact
refinement), :mod:`.figures` draws with the offscreen renderer of
:mod:`.render`, and :mod:`.report` runs it all into ``docs/results.md``
(``python benchmarks/evaluate.py``).
"""

from jaxbody.evaluation.experiments import locality, rebuild, refinement_study, table2, test_split, vertex_errors
from jaxbody.evaluation.render import contact_sheet, render
from jaxbody.evaluation.report import run_evaluation

__all__ = ["table2", "locality", "refinement_study", "rebuild", "vertex_errors", "test_split", "run_evaluation",
           "render", "contact_sheet"]
