"""Training, the offline stage: from a population of bodies to a model file.

Deformation gradients of every training body feed the Selector
(:mod:`.selector`: per-facet recursive feature elimination on det(Q), vmap-ed
closed-form regressions), the per-facet maps (:mod:`.facet_maps`) of RFE-local
and of the SPRING baseline (bound by the 16 parts of :mod:`.body_parts`), and
the global PCA baseline (:mod:`.global_map`); each method is collapsed into a
vertex basis (:mod:`.collapse`), the population's residual shape modes are
extracted (:mod:`.residual`), and :mod:`.pipeline` runs it all from a config.
"""

from jaxbody.training.pipeline import load_config, train, train_from_config
from jaxbody.training.selector import rfe_masks

__all__ = ["train", "train_from_config", "load_config", "rfe_masks"]
