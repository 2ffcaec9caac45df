"""The methods a model is trained with, by name: plain constants, so the command line needs no JAX to list them."""

__all__ = ["METHODS", "PAPER_METHODS", "METHOD_LABELS", "DEFAULT_METHOD"]

#: local_all: ours, the per-facet maps on all 19 measurements (no selection), the default (docs/selector.md
#: says why); rfe: the paper's RFE-local; spring and global: the baselines as the release builds them;
#: global_raw: ours, the global PCA of the unstandardized deformation entries.
METHODS = ("local_all", "rfe", "spring", "global", "global_raw")
PAPER_METHODS = ("rfe", "spring", "global")
DEFAULT_METHOD = "local_all"
METHOD_LABELS = {"local_all": "local, all 19 (ours)", "rfe": "RFE-local", "spring": "SPRING", "global": "global",
                 "global_raw": "global, raw PCA (ours)"}
