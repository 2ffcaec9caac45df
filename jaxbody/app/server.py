"""The interactive reshaping app (the paper's Fig. 2), in the browser, with viser.

`jaxbody app` serves a page with the body in the centre and one control panel
(viser has one, so the paper's "inputs right, sliders left" are two folders):
an input form for any subset of measurements (``height=170cm weight=65kg``)
and Predict (the Imputer fills the rest, with its uncertainty), the 19
sliders (cm, kg; mean +- 3 std) each with a lock, sex and method switches,
requested and measured values side by side, a pose (the body shown and
downloaded; the measurements stay the A-pose's), Reset, OBJ / rigged GLB downloads.

Sliders move as a person expects: typed, moved or locked values stay, and the
unlocked ones are re-imputed from them on every move, so "weight up" makes
the whole body heavier. "Hold all values" is the paper's mode (the others
unchanged); "Exact" (on) makes the body measure the locked values exactly
(:mod:`jaxbody.online.exact`). A locked combination far outside the real
population (Mahalanobis distance) is flagged. Each browser tab has its own
state; a re-render takes a few milliseconds server-side.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np

from jaxbody.app.address import check_address
from jaxbody.app.body import extended_sheet, has_skeleton, render_values, shown
from jaxbody.app.origin import guard_origin
from jaxbody.app.page import MAX_INPUT_CHARS, escape, sheet_table, slider_units, values_table, warning_text
from jaxbody.deformation.pose_names import POSES
from jaxbody.measurements.names import DISPLAY_NAMES, MEASUREMENT_NAMES
from jaxbody.measurements.plausibility import check_request
from jaxbody.measurements.units import parse_assignments
from jaxbody.model.body_model import BodyModel
from jaxbody.model.maps import DEFAULT_METHOD, METHOD_LABELS
from jaxbody.online.exact import TOLERANCE
from jaxbody.online.export import body_bytes
from jaxbody.online.prepare import prepare

__all__ = ["BodyApp"]


METHOD_BY_LABEL = {label: m for m, label in METHOD_LABELS.items()}


@dataclasses.dataclass
class _Session:
    """One browser tab's state."""

    sex: str
    method: str
    values: np.ndarray  # (19,) mm, kg: what the body is built from
    locked: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(19, bool))  # typed, moved or locked
    exact: bool = True  # the body measures exactly the locked values
    hold: bool = False  # the paper's mode: every value stays as it is, none re-imputed
    pose: str = "a"  # the shown and downloaded body's pose
    spread: np.ndarray | None = None
    warning: str = ""
    updating: bool = False
    renders: int = 0
    last_render_ms: float = 0.0


class BodyApp:
    """The viser server and its per-client sessions: ``models`` {sex: BodyModel}; ``host``, ``port`` where to
    serve (loopback by default; checked first, :func:`check_address`, a busy port refused unless
    ``allow_other_port``); ``environment_map``: viser's lighting (slow under software WebGL; tests turn it off);
    ``allowed_origins``: pages of other addresses that may connect (a reverse proxy's; :mod:`.origin`)."""

    def __init__(self, models: dict[str, BodyModel], host: str = "127.0.0.1", port: int = 8080, *,
                 environment_map: bool = True, allow_other_port: bool = False, allowed_origins: tuple = ()):
        import viser

        if not models:
            raise ValueError("the app needs at least one trained model")
        check_address(host, port, allow_other_port=allow_other_port)
        self.models = models
        self.environment_map = environment_map
        self.sessions: dict[int, _Session] = {}
        self.lock = threading.Lock()
        self._stats = {m: (np.asarray(model.train_measurements).mean(0), np.asarray(model.train_measurements).std(0))
                       for m, model in models.items()}
        # Compile the reshape, the exact solve and the Imputer once, before the first visitor.
        for model in models.values():
            mean = self._stats[model.sex][0]
            self._render_values(model, DEFAULT_METHOD, mean)
            self._render_values(model, DEFAULT_METHOD, mean, np.arange(19) == 1)
            model.imputer.impute(np.where(np.arange(19) == 1, mean, np.nan)[None], check=False)
        self.server = viser.ViserServer(host=host, port=port, label="jaxbody", verbose=False)
        guard_origin(self.server, tuple(allowed_origins))
        self.server.scene.set_up_direction("+z")
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(lambda client: self.sessions.pop(client.client_id, None))

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        self.server.stop()

    # --- rendering ------------------------------------------------------------
    _render_values = staticmethod(render_values)

    def _reimpute(self, s: _Session) -> None:
        """The unlocked values again from the locked ones (unless the paper's mode holds them all)."""
        if s.hold:
            return
        model = self.models[s.sex]
        # Unchecked here: a locked combination no person has is answered with the page's warning (_plausibility).
        s.values = model.imputer.impute(np.where(s.locked, s.values, np.nan)[None], check=False).values[0]

    def _plausibility(self, s: _Session) -> str:
        """The one joint check of :mod:`jaxbody.measurements.plausibility`, on the locked values, as page text."""
        try:
            found = check_request(self.models[s.sex].imputer, np.where(s.locked, s.values, np.nan))
        except ValueError as e:
            found = [str(e)]
        return warning_text(found)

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
        v, measured, _ = self._render_values(model, s.method, s.values)
        mesh = client.scene.add_mesh_simple("/body", vertices=v.astype(np.float32),
                                            faces=np.asarray(model.faces, np.uint32), color=(225, 190, 165),
                                            flat_shading=False)
        client.camera.up_direction = (0.0, 0.0, 1.0)
        # Close enough that the body fills most of the view's height when the page opens.
        client.camera.position = (0.0, -1.7, 0.9)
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
            exact_cb = gui.add_checkbox("Exact", initial_value=True,
                                        hint="the body measures exactly the locked values")
            hold_cb = gui.add_checkbox("Hold all values", initial_value=False,
                                       hint="the paper's mode: a slider changes its value only, none re-imputed")
            pose_dd = gui.add_dropdown("Pose", POSES, initial_value="a", hint="the body shown and downloaded: a "
                                       "(training), t, relaxed, sitting; measurements stay the A-pose's")
            reset = gui.add_button("Reset")
            obj_btn = gui.add_button("Download OBJ")
            glb_btn = gui.add_button("Download GLB")
            spring_btn = gui.add_button("Download OBJ, SPRING topology", hint="the release's 12500-vertex mesh")
        sliders, locks = {}, {}
        with gui.add_folder("Measurements"):
            for i, name in enumerate(MEASUREMENT_NAMES):
                unit, f = slider_units(name)
                lo, hi = self._range(sex, i)
                sliders[name] = gui.add_slider(f"{DISPLAY_NAMES[name]} ({unit})", min=round(lo * f, 1),
                                               max=round(hi * f, 1), step=0.1,
                                               initial_value=round(float(s.values[i]) * f, 1))
                locks[name] = gui.add_checkbox(f"lock {DISPLAY_NAMES[name].lower()}", initial_value=False)
        warning = gui.add_markdown("")
        table = gui.add_markdown(values_table(s.values, s.locked, s.spread, measured))
        sheet_btn = gui.add_button("Measure the full sheet", hint="21 more measurements, ISO 8559-1 names")
        sheet = gui.add_markdown("")

        def rerender():
            t0 = time.perf_counter()
            m = self.models[s.sex]
            meet = (np.ones(19, bool) if s.hold else s.locked) if s.exact else None
            verts, measured, miss = self._render_values(m, s.method, s.values, meet)
            if miss is not None and not s.hold:
                # Unlocked values are the exact body's own (the nearest body with the locked ones).
                s.values = np.where(s.locked, s.values, measured)
            mesh.vertices = shown(verts, s.pose)
            table.content = values_table(s.values, s.locked, s.spread, measured)
            sheet.content = ""  # the full sheet was of the body before: asked for again by its button
            text = self._plausibility(s)
            if miss is not None and miss > TOLERANCE:
                text += (f"\n\n**Not exactly reachable:** the nearest body misses a held value by {miss:.1f} "
                         "(mm, or 0.1 kg for weight).")
            s.warning = warning.content = text
            set_controls()
            s.renders += 1
            s.last_render_ms = (time.perf_counter() - t0) * 1000

        def set_controls():
            s.updating = True
            try:
                for i, name in enumerate(MEASUREMENT_NAMES):
                    unit, f = slider_units(name)
                    lo, hi = self._range(s.sex, i)
                    sl = sliders[name]
                    sl.min, sl.max = round(lo * f, 1), round(hi * f, 1)
                    value = float(np.clip(round(float(s.values[i]) * f, 1), sl.min, sl.max))
                    if sl.value != value:
                        sl.value = value
                    if locks[name].value != bool(s.locked[i]):
                        locks[name].value = bool(s.locked[i])
            finally:
                s.updating = False

        for i, name in enumerate(MEASUREMENT_NAMES):
            def on_slide(event, i=i, name=name):
                if s.updating:
                    return
                with self.lock:  # a value past the slider's range (a scripted client) is taken at the range's end
                    sl = sliders[name]
                    s.values[i] = float(np.clip(sl.value, sl.min, sl.max)) / slider_units(name)[1]
                    s.locked[i] = True  # a moved value stays
                    s.spread = None
                    self._reimpute(s)
                    rerender()

            def on_lock(event, i=i, name=name):
                if s.updating:
                    return
                with self.lock:
                    s.locked[i] = locks[name].value
                    self._reimpute(s)
                    rerender()
            sliders[name].on_update(on_slide)
            locks[name].on_update(on_lock)

        @exact_cb.on_update
        def _(event) -> None:
            with self.lock:
                s.exact = exact_cb.value
                rerender()

        @hold_cb.on_update
        def _(event) -> None:
            with self.lock:
                s.hold = hold_cb.value
                rerender()

        @predict.on_click
        def _(event) -> None:
            text = form.value
            if not text.strip():
                message.content = "**Nothing to predict from:** type one or more measurements, e.g. height=165cm"
                return
            try:
                if len(text) > MAX_INPUT_CHARS:
                    raise ValueError(f"the input is {len(text)} characters, more than {MAX_INPUT_CHARS}")
                known = parse_assignments(text.replace(",", " ").split())
                request = prepare(self.models[s.sex], known)  # the one request path: ranges, joint check, MICE
            except ValueError as e:
                message.content = f"**Could not read the input:** {escape(e)}"
                return
            with self.lock:
                spread = self.models[s.sex].imputer.impute(known, draws=10, check=False).spread
                s.values = request.rows[0]
                s.locked = request.given[0].copy()
                s.spread = spread[0]
                rerender()
            message.content = f"Predicted from {', '.join(known)}; the other {19 - len(known)} imputed (MICE)."

        @sex_dd.on_update
        def _(event) -> None:
            with self.lock:
                s.sex = sex_dd.value
                s.values = self._stats[s.sex][0].copy()
                s.locked[:] = False
                s.spread = None
                rerender()

        @method_dd.on_update
        def _(event) -> None:
            with self.lock:
                s.method = METHOD_BY_LABEL[method_dd.value]
                rerender()

        @pose_dd.on_update
        def _(event) -> None:
            with self.lock:
                s.pose = pose_dd.value
                rerender()

        @reset.on_click
        def _(event) -> None:
            with self.lock:
                s.values = self._stats[s.sex][0].copy()
                s.locked[:] = False
                s.spread = None
                rerender()
            message.content = ""

        def download(suffix, topology="anny"):
            m = self.models[s.sex]
            meet = (np.ones(19, bool) if s.hold else s.locked) if s.exact else None
            verts, _, _ = self._render_values(m, s.method, s.values, meet)
            pose = s.pose if has_skeleton(verts) else "a"  # a SPRING model's body has none
            name = f"jaxbody_{s.sex}_{s.method}_{pose}{'_spring' if topology == 'spring' else ''}.{suffix}"
            client.send_file_download(name, body_bytes(verts, m.faces, suffix, pose=pose, topology=topology),
                                      save_immediately=True)

        obj_btn.on_click(lambda event: download("obj"))
        glb_btn.on_click(lambda event: download("glb"))
        spring_btn.on_click(lambda event: download("obj", "spring"))

        @sheet_btn.on_click
        def _(event) -> None:
            meet = (np.ones(19, bool) if s.hold else s.locked) if s.exact else None
            verts = self._render_values(self.models[s.sex], s.method, s.values, meet)[0]
            sheet.content = sheet_table(extended_sheet(verts)) if has_skeleton(verts) else "Anny's topology only."

    def _range(self, sex, i):
        mean, std = self._stats[sex]
        return float(max(mean[i] - 3 * std[i], 0.0)), float(mean[i] + 3 * std[i])
