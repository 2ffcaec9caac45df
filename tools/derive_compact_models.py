"""Write the compact default models that ship in the package (``jaxbody/model/default-<sex>.npz``).

    python tools/derive_compact_models.py            # trains the default config first if the cache has none
    python tools/derive_compact_models.py --retrain  # trains it again whatever the cache holds

A fresh install answers ``jaxbody reshape`` and ``jaxbody demo`` with these,
before any Anny build or training: the default method and the paper's
RFE-local, what exact mode, the Imputer and the inverse fit need, float16
where it stays within 0.1 mm (:mod:`jaxbody.model.compact`). Rerun it when the
population (``jaxbody/measurements/real_people.npz``), a method or the model
format changes. The models are trained on Anny bodies (NAVER, Apache-2.0, CC0
assets) fitted to the SPRING release's CAESAR-derived tables (MIT, (c) 2019
Yanhong Zeng), which never ship; only what is derived from them does.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    from jaxbody.model.compact import TOLERANCE
    from jaxbody.model.file import default_model_path, load_model, save_model, shipped_model_path
    from jaxbody.online.reshape import reshape
    from jaxbody.training.pipeline import train_from_config

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--retrain", action="store_true", help="train the default config again first")
    args = p.parse_args()
    if args.retrain or not all(default_model_path(s).exists() for s in ("female", "male")):
        train_from_config("default")
    for sex in ("female", "male"):
        full = load_model(default_model_path(sex))
        out = shipped_model_path(sex)
        save_model(full, out, compact=True)
        small = load_model(out)
        # The compact model answers as the full one: every held-out body within TOLERANCE (float16 rounding).
        rows = {k: np.asarray(full.test_measurements)[:, i] for i, k in enumerate(_names())}
        worst = 0.0
        for method in small.methods:
            a = reshape(full, rows, method).vertices
            b = reshape(small, rows, method).vertices
            worst = max(worst, float(np.abs(a - b).max()))
        full_mb = Path(default_model_path(sex)).stat().st_size / 2**20
        print(f"{out}: {out.stat().st_size / 2**20:.1f} MB (full {full_mb:.0f} MB), methods {list(small.methods)}, "
              f"largest vertex difference {worst * 1000:.4f} mm on {len(full.test_measurements)} held-out bodies")
        if worst > TOLERANCE:
            raise SystemExit(f"the compact {sex} model is {worst * 1000:.3f} mm from the full one: over "
                             f"{TOLERANCE * 1000:g} mm")


def _names():
    from jaxbody.measurements.names import MEASUREMENT_NAMES

    return MEASUREMENT_NAMES


if __name__ == "__main__":
    main()
