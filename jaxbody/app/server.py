"""The interactive reshaping app (the paper's Fig. 2), in the browser, with viser.

`jaxbody app` serves a page with the body in the centre (smooth shading, floor
grid, a camera framing the whole body) and one control panel: an input form
where the user types any subset of measurements (``height=170cm weight=65kg``)
and presses Predict (the Imputer fills the rest, with its uncertainty), the 19
sliders (cm, kg; mean +- 3 std of the model's population), sex and method
switches, the measurements read off the current mesh beside the requested
ones, Reset, and OBJ / GLB downloads. viser has a single control panel, so the
paper's "inputs right, sliders left" become two folders of that panel.

Each browser tab (viser client) has its own state. A slider move re-renders
through the collapsed basis only (well under 50 ms server-side).
"""

from __future__ import annotations

import dataclasses
import threading
import time

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxbody.data.mesh_io import mesh_bytes
from jaxbody.measurements.measure import measure
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.measurements.units import check_plausible, parse_assignments
from jaxbody.online.body_model import BodyModel
from jaxbody.online.maps import DEFAULT_METHOD, METHOD_LABELS, features_of, reshape_vertices

__all__ = ["BodyApp", "slider_units"]


@eqx.filter_jit
def _render(model, values, method):
    """Vertices and their 19 measurements, one compiled call (the slider path)."""
    v = reshape_vertices(model, features_of(model, values), method)
    return v, measure(model.definition, v)

METHOD_BY_LABEL = {label: m for m, label in METHOD_LABELS.items()}


def slider_units(name: str) -> tuple[str, float]:
    """(unit label, factor from the API's mm/kg to the slider's unit)."""
    return ("kg", 1.0) if name == "weight" else ("cm", 0.1)


@dataclasses.dataclass
class _Session:
    """One browser tab's state."""

    sex: str
    method: str
    values: np.ndarray  # (19,) mm, kg: what the body is built from
    spread: np.ndarray | None = None
    updating: bool = False
    renders: int = 0
    last_render_ms: float = 0.0


class BodyApp:
    """The viser server and its per-client sessions.

    Args:
        models: {sex: BodyModel}, one or both sexes.
        host, port: where to serve (loopback by default).
        environment_map: viser's environment lighting (slow to decode under
            software WebGL; the tests turn it off).
    """

    def __init__(self, models: dict[str, BodyModel], host: str = "127.0.0.1", port: int = 8080, *,
                 environment_map: bool = True):
        import viser

        if not models:
            raise ValueError("the app needs at least one trained model")
        self.models = models
        self.environment_map = environment_map
        self.sessions: dict[int, _Session] = {}
        self.lock = threading.Lock()
        self._stats = {m: (np.asarray(model.train_measurements).mean(0), np.asarray(model.train_measurements).std(0))
                       for m, model in models.items()}
        # Compile the reshape and measuring once, before the first visitor.
        for model in models.values():
            self._render_values(model, DEFAULT_METHOD, self._stats[model.sex][0])
        self.server = viser.ViserServer(host=host, port=port, label="jaxbody", verbose=False)
        self.server.scene.set_up_direction("+z")
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(lambda client: self.sessions.pop(client.client_id, None))

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        self.server.stop()

    # --- rendering ------------------------------------------------------------
    @staticmethod
    def _render_values(model, method, values):
        v, m = _render(model, jnp.asarray(values, jnp.float32), method)
        return np.asarray(v), np.asarray(m)

    def _connect(self, client) -> None:
        sex = "female" if "female" in self.models else next(iter(self.models))
        mean = self._stats[sex][0]
        s = _Session(sex=sex, method=DEFAULT_METHOD, values=mean.copy())
        self.sessions[client.client_id] = s
        if not self.environment_map:
            # Plain lights instead of the environment map (quick under software WebGL).
            client.scene.configure_environment_map(hdri=None)
            client.scene.add_light_ambient("/ambient", intensity=0.6)
            client.scene.add_light_directional("/key", intensity=2.0, wxyz=(0.82, 0.41, -0.2, 0.35))
        client.scene.add_grid("/floor", width=3.0, height=3.0, plane="xy", cell_size=0.1, section_size=0.5)
        model = self.models[sex]
        v, measured = self._render_values(model, s.method, s.values)
        mesh = client.scene.add_mesh_simple("/body", vertices=v.astype(np.float32),
                                            faces=np.asarray(model.faces, np.uint32), color=(225, 190, 165),
                                            flat_shading=False)
        client.camera.up_direction = (0.0, 0.0, 1.0)
        client.camera.position = (0.0, -2.9, 1.0)
        client.camera.look_at = (0.0, 0.0, 0.85)

        gui = client.gui
        with gui.add_folder("Inputs"):
            form = gui.add_text("Measurements", initial_value="height=165cm weight=60kg",
                                hint="any subset, with units: mm cm m in, kg lb")
            predict = gui.add_button("Predict")
            message = gui.add_markdown("")
        with gui.add_folder("Body"):
            sex_dd = gui.add_dropdown("Sex", tuple(self.models), initial_value=sex)
            method_dd = gui.add_dropdown("Method", tuple(METHOD_BY_LABEL), initial_value=METHOD_LABELS[DEFAULT_METHOD])
            reset = gui.add_button("Reset")
            obj_btn = gui.add_button("Download OBJ")
            glb_btn = gui.add_button("Download GLB")
        sliders = {}
        with gui.add_folder("Measurements"):
            for i, name in enumerate(MEASUREMENT_NAMES):
                unit, f = slider_units(name)
                lo, hi = self._range(sex, i)
                sliders[name] = gui.add_slider(f"{name} ({unit})", min=round(lo * f, 1), max=round(hi * f, 1),
                                               step=0.1, initial_value=round(float(s.values[i]) * f, 1))
        table = gui.add_markdown(self._table(s, measured))

        def rerender():
            t0 = time.perf_counter()
            m = self.models[s.sex]
            verts, measured = self._render_values(m, s.method, s.values)
            mesh.vertices = verts.astype(np.float32)
            table.content = self._table(s, measured)
            s.renders += 1
            s.last_render_ms = (time.perf_counter() - t0) * 1000

        def set_sliders():
            s.updating = True
            try:
                for i, name in enumerate(MEASUREMENT_NAMES):
                    unit, f = slider_units(name)
                    lo, hi = self._range(s.sex, i)
                    sl = sliders[name]
                    sl.min, sl.max = round(lo * f, 1), round(hi * f, 1)
                    sl.value = float(np.clip(round(float(s.values[i]) * f, 1), sl.min, sl.max))
            finally:
                s.updating = False

        for i, name in enumerate(MEASUREMENT_NAMES):
            def on_slide(event, i=i, name=name):
                if s.updating:
                    return
                with self.lock:
                    s.values[i] = sliders[name].value / slider_units(name)[1]
                    s.spread = None
                    rerender()
            sliders[name].on_update(on_slide)

        @predict.on_click
        def _(event) -> None:
            try:
                known = parse_assignments(form.value.replace(",", " ").split())
                low, high, what = self.models[s.sex].plausible_range
                check_plausible(known, low, high, what=what)
            except ValueError as e:
                message.content = f"**Could not read the input:** {e}"
                return
            with self.lock:
                imputer = self.models[s.sex].imputer
                est, spread = imputer.impute(known, draws=10)
                det = imputer.impute(known)
                s.values = np.array([det[k] for k in MEASUREMENT_NAMES])
                s.spread = np.array([spread[k] for k in MEASUREMENT_NAMES])
                set_sliders()
                rerender()
            message.content = f"Predicted from {', '.join(known)}; the other {19 - len(known)} imputed (MICE)."

        @sex_dd.on_update
        def _(event) -> None:
            with self.lock:
                s.sex = sex_dd.value
                s.values = self._stats[s.sex][0].copy()
                s.spread = None
                set_sliders()
                rerender()

        @method_dd.on_update
        def _(event) -> None:
            with self.lock:
                s.method = METHOD_BY_LABEL[method_dd.value]
                rerender()

        @reset.on_click
        def _(event) -> None:
            with self.lock:
                s.values = self._stats[s.sex][0].copy()
                s.spread = None
                set_sliders()
                rerender()
            message.content = ""

        def download(suffix):
            m = self.models[s.sex]
            verts, _ = self._render_values(m, s.method, s.values)
            client.send_file_download(f"jaxbody_{s.sex}_{s.method}.{suffix}", mesh_bytes(verts, m.faces, suffix),
                                      save_immediately=True)

        obj_btn.on_click(lambda event: download("obj"))
        glb_btn.on_click(lambda event: download("glb"))

    def _range(self, sex, i):
        mean, std = self._stats[sex]
        return float(max(mean[i] - 3 * std[i], 0.0)), float(mean[i] + 3 * std[i])

    @staticmethod
    def _table(s: _Session, measured: np.ndarray) -> str:
        rows = ["| measurement | requested | on the mesh |", "|---|---|---|"]
        for i, name in enumerate(MEASUREMENT_NAMES):
            unit, f = slider_units(name)
            req = f"{s.values[i] * f:.1f}"
            if s.spread is not None and s.spread[i] > 0:
                req += f" ± {s.spread[i] * f:.1f}"
            rows.append(f"| {name} ({unit}) | {req} | {measured[i] * f:.1f} |")
        return "\n".join(rows)
