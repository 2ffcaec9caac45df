"""Regenerate every number and figure of docs/results.md (the paper's experiments).

Loads the default models (training them if none are cached), rebuilds
their datasets from the default config (checked against the models' dataset
hashes), and runs jaxbody.evaluation.run_evaluation.

    python benchmarks/evaluate.py [--n-refine 30] [--n-train 300]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from jaxbody.evaluation.report import run_evaluation
from jaxbody.model.file import default_model_path, load_model
from jaxbody.training.pipeline import config_dataset, load_config, train_from_config

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="default")
    ap.add_argument("--n-refine", type=int, default=30)
    ap.add_argument("--n-train", type=int, default=300)
    ap.add_argument("--docs", default=str(ROOT / "docs"))
    args = ap.parse_args()
    cfg = load_config(args.config)
    sexes = cfg.get("train", {}).get("sexes", ["female", "male"])
    if not all(default_model_path(s).exists() for s in sexes):
        train_from_config(args.config)
    models = {s: load_model(sex=s) for s in sexes}
    datasets = {s: config_dataset(cfg, s, progress=False)[0] for s in sexes}
    print(run_evaluation(models, datasets, args.docs, n_train=args.n_train, n_refine=args.n_refine,
                         paper_table=ROOT.parent / "shared" / "paper" / "table2.csv"))


if __name__ == "__main__":
    main()
