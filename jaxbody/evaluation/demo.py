"""The main job on a fresh machine (``jaxbody demo``): example bodies of both sexes written as OBJ, and a contact
sheet of them, from the default models: the trained ones in the cache, else the compact ones the package ships
(so a fresh install answers at once); another config's models are trained first where the cache has none."""

from __future__ import annotations

import io
from pathlib import Path

__all__ = ["run_demo", "EXAMPLES"]

EXAMPLES = [
    ("female", {"height": 1600, "weight": 55}),
    ("female", {"height": 1650, "weight": 75, "chest": 1050}),
    ("female", {"height": 1720, "weight": 95, "natural_waist": 1000, "maximum_hip": 1250}),
    ("male", {"height": 1750, "weight": 70}),
    ("male", {"height": 1850, "weight": 100, "chest": 1150}),
]


def run_demo(out_dir: str | Path = "demo_output", config: str = "default") -> Path:
    """Write EXAMPLES as ``body<i>_<sex>.obj`` and ``contact_sheet.png`` to out_dir (printing what it does),
    training the config's models first where the cache has none. Returns the contact sheet's path."""
    from PIL import Image

    from jaxbody.data.atomic import atomic_write_bytes
    from jaxbody.data.mesh_io import save_mesh
    from jaxbody.errors import FileFormatError
    from jaxbody.evaluation.render import contact_sheet, labelled, render
    from jaxbody.model.file import default_model_path, load_model, shipped_model_path
    from jaxbody.training import pipeline

    pipeline.load_config(config)  # a bad config is refused before anything is trained
    cached = default_model_path("female").exists() and default_model_path("male").exists()
    if not cached and config == "default" and all(shipped_model_path(s).exists() for s in ("female", "male")):
        print("using the compact default models that ship with jaxbody (`jaxbody train` builds the full ones, "
              "with every method)")
    elif not cached:
        print(f"no trained model in the cache ({default_model_path('female').parent}): training it from "
              f"the {config!r} config (first run only)")
        pipeline.train_from_config(config)
    else:
        try:
            for sex in ("female", "male"):
                load_model(sex=sex)
        except FileFormatError as e:  # an older format version, or a damaged file
            print(f"the cached model cannot be used ({e}): training it again")
            pipeline.train_from_config(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images = []
    for i, (sex, values) in enumerate(EXAMPLES):
        body = load_model(sex=sex).reshape(values)
        name = f"body{i}_{sex}.obj"
        save_mesh(out / name, body.vertices, body.faces)
        # One scale for every body (their heights compare), wide enough for a tall man's hands; front and side.
        views = [render(body.vertices, body.faces, height_px=400, azimuth_deg=a, extent=extent)
                 for a, extent in ((0, (-0.9, 0.9, -0.05, 2.05)), (90, (-0.4, 0.4, -0.05, 2.05)))]
        m = body.measured
        images.append(labelled(contact_sheet(views), f"{name}\n{m['height'] / 10:.0f} cm, {m['weight']:.0f} kg, "
                                                     f"chest {m['chest'] / 10:.0f} cm"))
        print(f"{name}: " + ", ".join(f"{k}={v:g}" for k, v in values.items()))
    buf = io.BytesIO()
    Image.fromarray(contact_sheet(images)).save(buf, format="PNG")
    atomic_write_bytes(out / "contact_sheet.png", buf.getvalue())
    print(f"wrote {len(EXAMPLES)} bodies and {out / 'contact_sheet.png'}")
    return out / "contact_sheet.png"
