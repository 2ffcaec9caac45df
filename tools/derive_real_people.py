"""Derive what ships of the real people: their statistics and Anny's closest body to each (writes real_people.npz).

    python tools/derive_real_people.py [--spring-dir ../shared/spring]

Reads the release's CAESAR-derived tables (``female_measurements.csv``, 1531
women; ``male_measurements.csv``, 1217 men; MIT, (c) 2019 Yanhong Zeng) from
``../shared/spring``, never copies them, and writes
``jaxbody/measurements/real_people.npz``: per sex the statistics of
:mod:`jaxbody.measurements.real_people` and, row for row, the Anny parameters
fitted by :func:`jaxbody.data.calibration.calibrate` with the shipped Anny
definition of each sex (run ``tools/derive_anny_definition.py`` first), what each
fitted body measures, and each body's smooth correction toward its person's
values (:mod:`jaxbody.training.correction`) with what the corrected body
measures. About 10 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def read_table(path: Path) -> np.ndarray:
    """An (n, 19) table of the release's CSV, columns in MEASUREMENT_NAMES order (weight_kg is weight)."""
    from jaxbody.measurements import MEASUREMENT_NAMES

    header = path.read_text().splitlines()[0].split(",")
    names = ["weight" if h == "weight_kg" else h for h in header]
    if sorted(names) != sorted(MEASUREMENT_NAMES):
        raise SystemExit(f"{path}: unexpected columns {header}")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    return table[:, [names.index(k) for k in MEASUREMENT_NAMES]]


def main():
    from jaxbody.data.calibration import calibrate
    from jaxbody.data.container import write_container
    from jaxbody.data.synth import synthesize_parameters
    from jaxbody.measurements import load_definition, measure_batch
    from jaxbody.measurements import real_people as rp
    from jaxbody.training.correction import (
        CORRECTION_TOLERANCE,
        apply_corrections,
        correction_fields,
        solve_corrections,
    )

    ap = argparse.ArgumentParser()
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    ap.add_argument("--out", default=str(ROOT / "jaxbody" / "measurements" / "real_people.npz"))
    args = ap.parse_args()
    arrays, header = {}, dict(attribution=rp.ATTRIBUTION, derived_by="tools/derive_real_people.py")
    for sex in ("female", "male"):
        definition = load_definition("anny", sex=sex)  # each sex measured by the definition carried from its mean
        header[f"{sex}_definition"] = definition.name
        table = read_table(Path(args.spring_dir) / f"{sex}_measurements.csv")
        st = rp.statistics_of(table)
        arrays.update({f"{sex}.n": np.array(st.n), f"{sex}.mean": st.mean, f"{sex}.std": st.std,
                       f"{sex}.corr": st.corr, f"{sex}.low": st.low, f"{sex}.high": st.high})
        pop = calibrate(sex, table, lambda v: np.asarray(measure_batch(definition, v), np.float64), progress=True)
        print(sex, "misfit (real std) by round:", np.round(pop.history, 3))
        heavy = pop.phenotype[:, 3] > 1
        print(sex, f"weight slider above 1: {heavy.mean():.1%}, largest {pop.phenotype[:, 3].max():.2f}, "
              f"largest crease score of those {pop.crease.max():.1f}")
        arrays.update({f"{sex}.phenotype": pop.phenotype.astype(np.float32), f"{sex}.local": pop.local.astype(
            np.float32), f"{sex}.fitted": pop.fitted.astype(np.float32)})
        # The stored (float32) parameters, so the corrections are solved on the very bodies a user rebuilds.
        bodies = synthesize_parameters(sex, pop.phenotype.astype(np.float32), pop.local.astype(np.float32),
                                       progress=False).vertices
        fields = correction_fields(sex, definition)
        amplitudes, residual = solve_corrections(definition, bodies, fields, table)
        corrected = measure_batch(definition, apply_corrections(bodies, fields, amplitudes))
        print(sex, f"corrected: {np.mean(residual <= CORRECTION_TOLERANCE):.1%} within tolerance, largest residual "
              f"{residual.max():.3f} (1 mm / 0.1 kg units)")
        arrays.update({f"{sex}.correction": amplitudes.astype(np.float32),
                       f"{sex}.corrected": np.asarray(corrected, np.float32)})
        header[f"{sex}_corrected_within_tolerance"] = float(np.mean(residual <= CORRECTION_TOLERANCE))
        header[f"{sex}_misfit_by_round"] = [float(h) for h in pop.history]
        header[f"{sex}_largest_crease_score"] = float(pop.crease.max())
    write_container(args.out, rp.FORMAT, rp.FORMAT_VERSION, header, arrays, compress=True)
    print(args.out)


if __name__ == "__main__":
    main()
