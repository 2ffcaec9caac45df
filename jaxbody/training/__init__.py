"""Training, the offline stage: from a population of bodies to a model file.

Deformation gradients of every training body feed the Selector
(:mod:`.selector`: per-facet recursive feature elimination on det(Q), vmap-ed
closed-form regressions), the per-facet maps (:mod:`.facet_maps`) of RFE-local
and of the SPRING baseline (bound by the 16 parts of :mod:`.body_parts`), and
the global PCA baseline (:mod:`.global_map`); each method is collapsed into a
vertex basis (:mod:`.collapse`), the population's residual shape modes are
extracted (:mod:`.residual`), and :mod:`.pipeline` runs it all from a config.
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "load_config": ".pipeline",
    "train": ".pipeline",
    "train_from_config": ".pipeline",
    "rfe_masks": ".selector",
})
