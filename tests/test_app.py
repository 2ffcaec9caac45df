"""Browser tests of the viser app: real headless Chromium (Debian's), driven by Playwright."""

import json
import os
import shutil
import socket
import time

import numpy as np
import pytest

CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def chromium_path():
    path = shutil.which("chromium")
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("Debian's chromium is missing: .ci/run installs it with apt-get")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return path


@pytest.fixture(scope="module")
def app(mini_model_path):
    from jaxbody.app.server import BodyApp
    from jaxbody.model.file import load_model

    models = {"female": load_model(mini_model_path), "male": load_model(mini_model_path.parent / "model-male.npz")}
    app = BodyApp(models, port=free_port(), environment_map=False)
    yield app
    app.stop()


def test_binds_loopback_by_default(app):
    assert app.server.get_host() == "127.0.0.1"


@pytest.mark.slow
def test_page_shows_body_and_slider_updates_mesh(app, tmp_path):
    from PIL import Image
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_FLAGS, headless=True)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(app.url)
        page.wait_for_function("document.querySelectorAll('[role=slider]').length >= 19", timeout=120_000)
        page.wait_for_function(
            "(() => { const c = document.querySelector('canvas[data-engine]');"
            " return c && getComputedStyle(c).opacity === '1'; })()", timeout=120_000)
        (session,) = app.sessions.values()
        # Wait until the first frames with the body are drawn.
        page.wait_for_timeout(0)
        shot1 = tmp_path / "before.png"
        deadline = time.time() + 60
        while True:
            page.screenshot(path=str(shot1))
            img = np.asarray(Image.open(shot1).convert("L"), float)
            if img.std() > 5 or time.time() > deadline:
                break
        assert img.std() > 5, "the page is blank"
        renders = session.renders
        weight_before = session.values[0]

        # Drag the height slider's thumb to the right.
        thumb = page.locator("[role=slider]").nth(1)
        box = thumb.bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.down()
        page.mouse.move(box["x"] + box["width"] / 2 + 60, box["y"] + box["height"] / 2, steps=8)
        page.mouse.up()
        deadline = time.time() + 30
        while session.renders == renders and time.time() < deadline:
            time.sleep(0.1)
        assert session.renders > renders, "the slider's callback did not fire"
        # The re-render time is reported, not asserted (a timing on a shared CI machine).
        print(f"server-side re-render after a slider move (exact on): {session.last_render_ms:.1f} ms")
        assert session.locked[1] and session.exact  # the moved value is locked, and met exactly
        moved = session.values[1]
        assert abs(app._render_values(app.models["female"], session.method, session.values,
                                      session.locked)[1][1] - moved) <= 0.5
        # The unlocked values were re-imputed from the locked height (a taller body is a heavier one).
        assert session.values[0] != pytest.approx(weight_before) and not session.locked[0]
        shot2 = tmp_path / "after.png"
        deadline = time.time() + 30
        while True:
            page.screenshot(path=str(shot2))
            img2 = np.asarray(Image.open(shot2).convert("L"), float)
            if np.abs(img2 - img).mean() > 0.2 or time.time() > deadline:
                break
        assert np.abs(img2 - img).mean() > 0.2, "the body on screen did not change"
        if os.environ.get("JAXBODY_SCREENSHOT"):
            shutil.copy(shot2, os.environ["JAXBODY_SCREENSHOT"])

        # Typed input: a bad value shows a message in the page; a good one predicts the body.
        form = page.locator("input[value='height=165cm weight=60kg']").element_handle()
        form.fill("height=170 weight=60kg")
        form.press("Enter")
        page.get_by_role("button", name="Predict").click()
        page.get_by_text("Could not read the input").wait_for(timeout=30_000)
        assert "no unit" in page.content()
        form.fill("height=172cm weight=68kg")
        form.press("Enter")
        page.get_by_role("button", name="Predict").click()
        deadline = time.time() + 30
        while abs(session.values[1] - 1720.0) > 1e-3 and time.time() < deadline:
            time.sleep(0.1)
        assert session.values[1] == pytest.approx(1720.0) and session.values[0] == pytest.approx(68.0)
        assert session.spread is not None and session.spread[2] > 0  # uncertainty of an imputed one
        page.get_by_text("Predicted from height, weight").wait_for(timeout=30_000)
        assert session.locked[[0, 1]].all() and not session.locked[2:].any()

        # The exact switch: off, the body is the method's plain one.
        page.get_by_label("Exact", exact=True).click()
        deadline = time.time() + 30
        while session.exact and time.time() < deadline:
            time.sleep(0.1)
        assert not session.exact
        page.get_by_label("Exact", exact=True).click()
        deadline = time.time() + 30
        while not session.exact and time.time() < deadline:
            time.sleep(0.1)
        assert session.exact

        # Export: the OBJ button sends a file download of the current body.
        with page.expect_download(timeout=60_000) as download:
            page.get_by_role("button", name="Download OBJ", exact=True).click()
        path = tmp_path / download.value.suggested_filename
        download.value.save_as(path)
        from jaxbody.data.mesh_io import read_obj

        verts, faces = read_obj(path)
        assert verts.shape == (13718, 3) and faces.shape == (27420, 3)
        assert verts[:, 2].max() - verts[:, 2].min() == pytest.approx(1.72, abs=0.05)
        # The same body on the SPRING release's topology (the shipped correspondence).
        with page.expect_download(timeout=60_000) as download:
            page.get_by_role("button", name="Download OBJ, SPRING topology").click()
        assert download.value.suggested_filename.endswith("_spring.obj")
        download.value.save_as(tmp_path / "spring.obj")
        spring_verts, spring_faces = read_obj(tmp_path / "spring.obj")
        assert spring_verts.shape == (12500, 3) and spring_faces.shape == (25000, 3)
        assert np.ptp(spring_verts[:, 2]) == pytest.approx(np.ptp(verts[:, 2]), abs=0.01)

        # The pose selector: the T-pose shown and downloaded as a rigged GLB; the measurements stay the A-pose's.
        page.get_by_label("Pose").click()
        page.get_by_role("option", name="t", exact=True).click()
        deadline = time.time() + 30
        while session.pose != "t" and time.time() < deadline:
            time.sleep(0.1)
        assert session.pose == "t"
        with page.expect_download(timeout=60_000) as download:
            page.get_by_role("button", name="Download GLB").click()
        assert download.value.suggested_filename.endswith("_t.glb")
        download.value.save_as(tmp_path / "t.glb")
        from jaxbody.data.mesh_io import load_mesh

        data = (tmp_path / "t.glb").read_bytes()
        doc = json.loads(data[20:20 + int.from_bytes(data[12:16], "little")])
        assert len(doc["skins"][0]["joints"]) == 104 and any("rotation" in n for n in doc["nodes"])
        # The bound mesh is the training pose: the OBJ's body (re-rendered since, exact mode's unlocked values
        # follow the body by up to 2 mm over the renders between), standing 1.72 m tall, not the T-pose's.
        rest, _ = load_mesh(tmp_path / "t.glb")
        assert rest.shape == verts.shape and np.abs(rest - verts).max() < 0.005
        assert np.ptp(rest[:, 2]) == pytest.approx(1.72, abs=0.001) and np.ptp(rest[:, 0]) < np.ptp(verts[:, 0]) + 0.01

        # The full sheet: 21 more measurements of the body on the page, on demand.
        page.get_by_role("button", name="Measure the full sheet").click()
        page.get_by_text("Underbust girth").wait_for(timeout=60_000)
        assert "Shoulder width" in page.content() and "Calf girth" in page.content()

        # A second tab has its own state: its body is the mean one, the first tab's stays predicted.
        page2 = browser.new_page(viewport={"width": 1280, "height": 800})
        page2.goto(app.url)
        page2.wait_for_function("document.querySelectorAll('[role=slider]').length >= 19", timeout=120_000)
        assert len(app.sessions) == 2
        other = next(x for x in app.sessions.values() if x is not session)
        assert other.values[1] != pytest.approx(1720.0) and session.values[1] == pytest.approx(1720.0)
        browser.close()


def test_bad_addresses_are_refused_at_once(app, mini_model_path, capsys):
    from jaxbody.app.address import check_address
    from jaxbody.cli import main

    for port in (0, 99999, -1):
        with pytest.raises(ValueError, match="--port must be"):
            check_address("127.0.0.1", port)
    with pytest.raises(ValueError, match="--host 'not_a_host'"):
        check_address("not_a_host", 8080)
    with pytest.raises(ValueError, match="cannot listen"):
        check_address("10.255.255.1", free_port())  # not this machine's address
    busy = app.server.get_port()
    with pytest.raises(ValueError, match="in use"):
        check_address("127.0.0.1", busy)
    check_address("127.0.0.1", busy, allow_other_port=True)
    t0 = time.time()
    assert main(["app", "--model", str(mini_model_path), "--port", "99999"]) == 2
    assert main(["app", "--model", str(mini_model_path), "--port", str(busy)]) == 2
    err = capsys.readouterr().err
    assert "--port must be" in err and "in use" in err and time.time() - t0 < 60


# --- without a browser: viser's protocol (jaxbody.app.remote), the hardening of the app ------------------------

@pytest.fixture(scope="module")
def remote_app(mini_model_path):
    from jaxbody.app.server import BodyApp
    from jaxbody.model.file import load_model

    app = BodyApp({"female": load_model(mini_model_path)}, port=free_port(), environment_map=False,
                  allowed_origins=("https://proxy.example",))
    yield app
    app.stop()


def _tab(app, origin="self", timeout=60):
    from jaxbody.app.remote import RemoteSession

    r = RemoteSession(app.url, origin=app.url if origin == "self" else origin, timeout=timeout)
    r.wait_for(lambda r: "Height (cm)" in r.labels)
    return r


def test_origin_rule():
    from jaxbody.app.origin import origin_allowed

    assert origin_allowed("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert origin_allowed("http://LOCALHOST:8080", "localhost:8080")
    assert origin_allowed("https://bodies.example.com", "bodies.example.com", ("https://bodies.example.com",))
    assert not origin_allowed("http://evil.example:8080", "evil.example:8080")  # DNS rebinding
    assert origin_allowed(None, "127.0.0.1:8080")  # not a browser
    assert not origin_allowed("http://evil.example", "127.0.0.1:8080")
    assert not origin_allowed("http://127.0.0.1:9999", "127.0.0.1:8080")
    assert not origin_allowed("null", "127.0.0.1:8080")
    assert not origin_allowed("http://127.0.0.1:8080", None)
    assert not origin_allowed("file://", "127.0.0.1:8080")
    assert origin_allowed("https://proxy.example/", "127.0.0.1:8080", ("https://proxy.example",))
    assert origin_allowed("http://anything", "x", ("*",))


def test_websocket_of_another_origin_is_closed(remote_app):
    from websockets.exceptions import ConnectionClosed

    from jaxbody.app.origin import POLICY_VIOLATION

    before = len(remote_app.sessions)
    for origin in ("http://evil.example", "null", remote_app.url.rsplit(":", 1)[0] + ":1"):
        with pytest.raises(ConnectionClosed) as info:
            _tab(remote_app, origin, timeout=20)
        assert info.value.rcvd.code == POLICY_VIOLATION
    assert len(remote_app.sessions) == before  # no session was made for them
    for origin in ("self", None, "https://proxy.example"):
        _tab(remote_app, origin).close()


def test_input_box_is_escaped_and_empty_input_says_so(remote_app):
    r = _tab(remote_app)
    try:
        r.set_value("Measurements", "   ")
        r.click("Predict")
        r.wait_for(lambda r: r.markdown_containing("Nothing to predict"))
        for typed, raw in (("<b>bold</b>", "<b>"), ("<img src=x onerror=alert(1)>", "<img"),
                           ("[x](http://evil.example)", "](")):
            r.set_value("Measurements", typed)
            r.click("Predict")
            r.wait_for(lambda r: r.markdown_containing("Could not read"))
            (shown,) = r.markdown_containing("Could not read")
            assert raw not in shown
            r.contents = {k: v for k, v in r.contents.items() if "Could not read" not in v}
        r.set_value("Measurements", "height=165cm " * 100)
        r.click("Predict")
        r.wait_for(lambda r: r.markdown_containing("more than 1000"))
        r.set_value("Measurements", "height=165cm weight=60lb")
        r.click("Predict")
        r.wait_for(lambda r: r.markdown_containing("body mass index"))
    finally:
        r.close()


def test_sessions_do_not_see_each_other(remote_app):
    tabs = [_tab(remote_app) for _ in range(3)]
    try:
        for i, r in enumerate(tabs):
            r.set_value("Height (cm)", 160.0 + 5 * i)
        for i, r in enumerate(tabs):
            r.wait_for(lambda r, i=i: r.markdown_containing(f"| {160.0 + 5 * i:.1f} (locked)"))
            for j in range(3):
                if j != i:
                    assert not r.markdown_containing(f"| {160.0 + 5 * j:.1f} (locked)")
        tabs[0].set_value("Height (cm)", 10_000.0)  # past the slider's range: taken at its end
        tabs[0].wait_for(lambda r: r.markdown_containing("(locked)") and not r.markdown_containing("| 160.0 (locked)"))
        assert not tabs[0].markdown_containing("10000.0")
    finally:
        for r in tabs:
            r.close()


def test_an_impossible_locked_combination_is_answered_with_a_warning(remote_app):
    """Locked values no person has (a body mass index of 2.5) are not re-imputed into an error: the unlocked ones
    still follow, and the page's warning says why the body is an extrapolation."""
    from jaxbody.app.server import _Session

    s = _Session(sex="female", method="local_all", values=remote_app._stats["female"][0].copy())
    s.values[:2] = 10.0, 2000.0  # weight (kg), height (mm)
    s.locked[:2] = True
    remote_app._reimpute(s)
    assert s.values[0] == 10.0 and s.values[1] == 2000.0 and np.isfinite(s.values).all()
    assert "body mass index" in remote_app._plausibility(s)
