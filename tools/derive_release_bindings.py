"""Derive the SPRING part bindings shipped in ``configs/spring_parts.toml`` from the release's own table.

Reads ``../shared/spring/part_bindings.csv`` (the Zeng, Fu and Chao release, MIT licence, Copyright (c) 2019
Yanhong Zeng: each of its 16 parts by colour, and the measurements bound to it), maps each colour to a part kind
through the config's ``[spring_colours]`` table, checks that both sides of every limb are bound alike, and
rewrites the config's ``[parts]`` tables (the ``[anny_bones]`` and ``[spring_colours]`` tables are kept).

    python tools/derive_release_bindings.py [--shared ../shared/spring]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from jaxbody.training.body_parts import PART_NAMES, part_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "spring_parts.toml"


def release_bindings(csv_path: Path, colours: dict[str, str]) -> dict[str, list[str]]:
    """{part kind: [measurement, ...]} from the release's table, both sides checked to agree."""
    by_kind: dict[str, list[str]] = {}
    with open(csv_path, newline="") as fh:
        for row in csv.DictReader(fh):
            key = " ".join(f"{float(row[c]):.6f}" for c in "rgb")
            if key not in colours:
                raise ValueError(f"{csv_path}: colour {key} of part {row['part']} is not in [spring_colours]")
            kind, bound = colours[key], row["measurements"].split()
            if kind in by_kind and sorted(by_kind[kind]) != sorted(bound):
                raise ValueError(f"{csv_path}: the two sides of {kind} are bound differently")
            by_kind[kind] = bound
    missing = sorted(set(PART_NAMES) - set(by_kind))
    if missing:
        raise ValueError(f"{csv_path}: no part of kind {missing}")
    return by_kind


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(ROOT.parent / "shared" / "spring"))
    args = ap.parse_args()
    cfg = part_config(CONFIG)
    bindings = release_bindings(Path(args.shared) / "part_bindings.csv", cfg["spring_colours"])
    lines = ["# The 16 rigid body parts of the SPRING method (Yang et al. 2014) and the measurements bound to each,",
             "# as the Zeng, Fu and Chao release binds them (its part table, MIT licence, Copyright (c) 2019 Yanhong",
             "# Zeng), written by tools/derive_release_bindings.py. A facet is regressed on the union of its three",
             "# vertices' parts' bindings. Both sides of a limb share one binding.", ""]
    for kind in PART_NAMES:
        lines += [f"[parts.{kind}]", "measurements = [" + ", ".join(f'"{m}"' for m in bindings[kind]) + "]", ""]
    lines += ["# Anny: each vertex goes to the part of its most-weighted skinning bone.", "[anny_bones]"]
    lines += [f"{kind} = [" + ", ".join(f'"{b}"' for b in bones) + "]" for kind, bones in cfg["anny_bones"].items()]
    lines += ["", "# SPRING topology: the vertex colours of body_part.obj (r g b) -> part.", "[spring_colours]"]
    lines += [f'"{c}" = "{kind}"' for c, kind in cfg["spring_colours"].items()]
    CONFIG.write_text("\n".join(lines) + "\n")
    print(CONFIG)


if __name__ == "__main__":
    main()
