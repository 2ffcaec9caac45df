"""Hardening, second pass (issue 31): inputs a hostile probe found mishandled, each refused or taken as it should be.

Numbers too large for a float and non-finite values with units, measurement names in any spelling, output paths
through symbolic links that loop, meshes in inches, leaning, with a spike or in scanner coordinates, scans that
hold more than the body, and the app's Host and Origin checks (DNS rebinding).
"""

from __future__ import annotations

import os
import socket
from fractions import Fraction

import numpy as np
import pytest

# --- 1. numbers that overflow a float --------------------------------------------------------------------------


@pytest.mark.parametrize("value", [10**400, -(10**400), Fraction(10**400, 3), 10**5000, [1650, 10**400]],
                         ids=["1e400", "-1e400", "fraction", "1e5000", "in-a-batch"])
def test_a_number_too_large_for_a_float_is_refused_as_not_finite(value):
    from jaxbody.measurements.request import query_rows, request_rows

    for parse in (request_rows, query_rows):
        with pytest.raises(ValueError, match=r"^height = .* is not a finite number") as info:
            parse({"height": value})
        assert len(str(info.value)) < 200  # the number is not printed in full


def test_large_python_ints_that_fit_a_float_are_numbers():
    from jaxbody.measurements.request import request_rows

    rows, batch = request_rows({"height": [1650, 10**20]})  # numpy keeps 10**20 as an object
    assert batch and rows[1, 1] == 1e20 and rows.dtype == np.float64
    with pytest.raises(TypeError, match="not all numbers"):
        request_rows({"height": [1650, None]})


# --- 2. output paths through symbolic links that loop -----------------------------------------------------------


def test_an_output_path_through_a_looping_link_is_refused(tmp_path):
    from jaxbody.data.atomic import atomic_write_bytes, check_output_path

    os.symlink("lb.obj", tmp_path / "la.obj")
    os.symlink("la.obj", tmp_path / "lb.obj")
    os.symlink("dl", tmp_path / "dl")
    for path, link in ((tmp_path / "la.obj", "la.obj"), (tmp_path / "dl" / "x.obj", "dl")):
        with pytest.raises(ValueError, match=rf"cannot write .*{link} is a symbolic link that loops"):
            check_output_path(str(path), (".obj",))
        with pytest.raises(OSError, match="symbolic link that loops"):  # not RuntimeError("Symlink loop")
            atomic_write_bytes(path, b"x")


def test_an_output_folder_that_is_a_link_to_nothing_is_refused_and_a_good_link_is_written_through(tmp_path):
    from jaxbody.data.atomic import atomic_write_bytes, check_output_path

    os.symlink("nowhere", tmp_path / "dn")
    with pytest.raises(ValueError, match="dn is a symbolic link to nowhere, which does not exist"):
        check_output_path(str(tmp_path / "dn" / "x.obj"), (".obj",))
    (tmp_path / "real").mkdir()
    os.symlink("real", tmp_path / "folder")
    os.symlink("target.obj", tmp_path / "real" / "link.obj")
    check_output_path(str(tmp_path / "folder" / "link.obj"), (".obj",))
    atomic_write_bytes(tmp_path / "folder" / "link.obj", b"x")
    assert (tmp_path / "real" / "target.obj").read_bytes() == b"x" and (tmp_path / "real" / "link.obj").is_symlink()


# --- 3. non-finite values at the command line -------------------------------------------------------------------


@pytest.mark.parametrize("item", ["height=Infinitycm", "height=-infcm", "height=+INFINITY", "height=NaNcm",
                                  "height=nan", "weight=-Infkg", "height=1e400cm", "height=inf"])
def test_non_finite_values_are_refused_before_the_unit(item):
    from jaxbody.measurements.units import parse_assignments

    with pytest.raises(ValueError, match="is not a finite number") as info:
        parse_assignments([item])
    assert "unit" not in str(info.value)


def test_values_and_units_still_read():
    from jaxbody.measurements.units import parse_assignments

    assert parse_assignments(["height=1.65e2cm", "weight=-0kg"]) == {"height": 1650.0, "weight": 0.0}
    with pytest.raises(ValueError, match="'ft' is not a length unit"):
        parse_assignments(["height=5ft"])
    with pytest.raises(ValueError, match="'1.6.5' is not a number"):
        parse_assignments(["height=1.6.5cm"])


# --- 4. measurement names: the API and the CLI take the same spellings -------------------------------------------


@pytest.mark.parametrize("spelt, name", [("Height", "height"), ("HEIGHT", "height"), (" height ", "height"),
                                         ("Belly-Button Waist", "belly_button_waist"),
                                         ("neck-shoulder-elbow-wrist", "neck_shoulder_elbow_wrist")])
def test_names_are_taken_in_any_case_and_with_dashes_or_spaces(spelt, name):
    from jaxbody.measurements.names import MEASUREMENT_NAMES
    from jaxbody.measurements.request import request_rows
    from jaxbody.measurements.units import parse_assignments

    rows, _ = request_rows({spelt: 1650})
    assert rows[0, MEASUREMENT_NAMES.index(name)] == 1650
    unit = "kg" if name == "weight" else "mm"
    if " " not in spelt.strip():  # the CLI splits its arguments at spaces
        assert parse_assignments([f"{spelt}=1650{unit}"]) == {name: 1650.0}


@pytest.mark.parametrize("spelt", ["Hieght", "HEIGTH", "hieght"])
def test_a_misspelt_name_gets_the_closest_real_one_in_the_api_and_the_cli(spelt):
    from jaxbody.measurements.request import request_rows
    from jaxbody.measurements.units import parse_assignments

    for attempt in (lambda: request_rows({spelt: 1650}), lambda: parse_assignments([f"{spelt}=165cm"])):
        with pytest.raises(ValueError, match=r"unknown measurement .*\(did you mean 'height'\?\)"):
            attempt()


def test_a_name_given_twice_under_two_spellings_is_refused():
    from jaxbody.measurements.request import request_rows
    from jaxbody.measurements.units import check_plausible, parse_assignments

    with pytest.raises(ValueError, match=r"height is given twice \(as 'height' and 'Height'\)"):
        request_rows({"height": 1650, "Height": 1700})
    with pytest.raises(ValueError, match="height is given twice"):
        parse_assignments(["height=165cm", "Height=170cm"])
    low, high = np.zeros(19), np.full(19, 1e4)
    check_plausible({"Height": 1650.0}, low, high)
    with pytest.raises(ValueError, match="height = 0 mm: a body.s measurements are positive"):
        check_plausible({"Height": 0.0}, low, high)


# --- 5. meshes ----------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def anny_bodies():
    """One Anny body of each sex in its rest A-pose (float64, m), the faces and the Anny definition."""
    import jaxbody

    bodies = [np.asarray(jaxbody.synthesize(sex, n=1, seed=1, progress=False).vertices[0], np.float64)
              for sex in ("female", "male")]
    faces = np.asarray(jaxbody.synthesize("female", n=1, seed=1, progress=False).faces)
    return bodies, faces, jaxbody.load_definition("anny")


def _rot_x(degrees: float) -> np.ndarray:
    t = np.radians(degrees)
    return np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])


def test_unit_hints_name_every_unit_that_gives_a_standing_body_the_ordinary_height_first():
    from jaxbody.data.topology import unit_hint

    assert unit_hint(65.0) == ("it looks like it is in inches (1.65 m tall: scale it by 0.0254), or else in "
                               "centimetres (0.65 m tall: scale it by 1/100)")
    assert unit_hint(1650.0) == "it looks like it is in millimetres (1.65 m tall: scale it by 1/1000)"
    assert unit_hint(165.0) == "it looks like it is in centimetres (1.65 m tall: scale it by 1/100)"
    assert "feet" in unit_hint(5.4) and unit_hint(10.0) == ""
    # No unit gives an ordinary adult (a body scaled by 5: 8.2 units, 2.51 m in feet): a guess, not "looks like".
    assert unit_hint(8.244) == ("no unit makes it a standing body of an ordinary adult's height (1.2 to 2.3 m); if "
                                "it is in feet (2.51 m tall: scale it by 0.3048), it is taller than nearly every adult")
    assert unit_hint(3.5).endswith("shorter than nearly every adult") and "feet (1.07 m" in unit_hint(3.5)


def test_an_anny_body_in_its_a_pose_passes_and_in_inches_is_told_so(anny_bodies):
    from jaxbody.data.topology import check_body_mesh

    bodies, faces, anny = anny_bodies
    for v in bodies:
        check_body_mesh(v, faces, anny)
    with pytest.raises(ValueError, match=r"in inches \(1\.6\d m tall: scale it by 0\.0254\), or else in centimetres"):
        check_body_mesh(bodies[0] / 0.0254, faces, anny)


def test_a_leaning_body_is_refused(anny_bodies):
    from jaxbody.data.topology import check_body_mesh

    bodies, faces, anny = anny_bodies
    v = bodies[0]
    check_body_mesh(v @ _rot_x(3).T, faces, anny)  # within a standing body's lean
    for degrees in (20, -20, 45):
        with pytest.raises(ValueError, match=r"leans: its long axis is \d+ degrees from z .*level it"):
            check_body_mesh(v @ _rot_x(degrees).T, faces, anny)


def test_a_mesh_with_a_spike_is_refused_naming_the_vertex(anny_bodies):
    from jaxbody.data.topology import check_body_mesh

    bodies, faces, anny = anny_bodies
    for i in (5000, int(np.argmax(bodies[0][:, 2]))):  # a vertex of the trunk, the crown
        v = bodies[0].copy()
        v[i, 2] += 1.0
        with pytest.raises(ValueError, match=rf"is broken: vertex {i} sticks out 100 cm from its neighbours"):
            check_body_mesh(v, faces, anny)
    # Two neighbours pulled out together keep each other in their rings: the edge to the body gives them away.
    a, b = (int(x) for x in faces[0, :2])
    v = bodies[0].copy()
    v[[a, b], 2] += 1.0
    with pytest.raises(ValueError, match=rf"vertex ({a}|{b}) sticks out"):
        check_body_mesh(v, faces, anny)


def test_real_bodies_lie_well_inside_the_mesh_limits(anny_bodies):
    """The limits were set with a wide margin from real bodies (the figures beside the constants)."""
    from jaxbody.data.topology import (
        MAX_EDGE_RATIO,
        MAX_RING_OFFSET,
        MAX_TILT,
        _edges,
        ring_offsets,
        tilt_degrees,
    )

    bodies, faces, _ = anny_bodies
    edges = _edges(faces)
    for v in bodies:
        lengths = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
        assert tilt_degrees(v) < MAX_TILT / 2
        assert ring_offsets(v, faces).max() < MAX_RING_OFFSET / 3
        assert lengths.max() / np.median(lengths) < MAX_EDGE_RATIO / 3


def test_the_spring_means_pass_and_are_refused_leaning(spring_dir):
    import jaxbody
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.data.topology import check_body_mesh

    for sex in ("female", "male"):
        v, f = read_obj(spring_dir / f"{sex}_mean.obj")
        definition = jaxbody.load_definition(str(spring_dir / "body_control_points.txt"), mesh=(v, f))
        check_body_mesh(v, f, definition)
        with pytest.raises(ValueError, match="leans"):
            check_body_mesh(v @ _rot_x(20).T, f, definition)
        # A SPRING vertex's ring is 4 mm (the crown) to 18 mm wide: 5 cm up on the crown, 10 cm on the trunk is a spike.
        for i, pull in ((int(np.argmax(v[:, 2])), 0.05), (100, 0.1)):
            spiked = v.copy()
            spiked[i, 2] += pull
            with pytest.raises(ValueError, match=rf"vertex {i} sticks out {100 * pull:.0f} cm"):
                check_body_mesh(spiked, f, definition)


def test_a_body_in_scanner_coordinates_measures_as_at_home_once_centred(anny_bodies):
    import jaxbody
    from jaxbody.data.topology import centred

    bodies, faces, anny = anny_bodies
    home = bodies[0]
    far = home + np.array([1e5, 1e5, 0.0])
    moved, offset = centred(far)
    assert moved.dtype == np.float64 and np.allclose(moved + offset, far, rtol=0, atol=1e-9)
    assert abs(moved[:, 2].min()) < 1e-9 and np.abs(moved[:, :2]).max() < 1.0
    at_home = np.asarray(jaxbody.measure(anny, home), np.float64)
    got = np.asarray(jaxbody.measure(anny, moved), np.float64)
    np.testing.assert_allclose(got[1:], at_home[1:], rtol=0, atol=0.1)  # mm
    np.testing.assert_allclose(got[0], at_home[0], rtol=1e-4)  # kg
    # jaxbody.measure centres a float64 body itself; the same body in float32 is where the millimetres go.
    np.testing.assert_allclose(np.asarray(jaxbody.measure(anny, far), np.float64)[1:], at_home[1:], atol=0.1)
    assert np.abs(np.asarray(jaxbody.measure(anny, far.astype(np.float32)), np.float64)[1:] - at_home[1:]).max() > 10


def test_coordinates_too_large_for_float64_are_refused():
    from jaxbody.data.topology import centred

    v = np.random.default_rng(0).normal(size=(100, 3))
    with pytest.raises(ValueError, match=r"coordinates up to 2e\+09 m from the origin, beyond 1e\+09 m"):
        centred(v + 2e9, source="scan.obj")
    with pytest.raises(ValueError, match="NaN or infinite"):
        centred(np.where(np.arange(300).reshape(100, 3) == 7, np.nan, v))
    with pytest.raises(ValueError, match=r"shape \(V, 3\)"):
        centred(v[:, :2])


@pytest.mark.parametrize("suffix", ["stl", "ply", "glb"])
def test_a_file_of_float32_coordinates_far_out_is_refused_and_near_is_read(tmp_path, suffix):
    import trimesh

    from jaxbody.data.mesh_io import load_mesh, read_points

    sphere = trimesh.creation.icosphere(2)
    far, near = tmp_path / f"far.{suffix}", tmp_path / f"near.{suffix}"
    # trimesh's exporters write float32 coordinates in all three: 1e5 m out they are 7.8 mm apart.
    far.write_bytes(trimesh.Trimesh(sphere.vertices + 1e5, sphere.faces, process=False).export(file_type=suffix))
    near.write_bytes(trimesh.Trimesh(sphere.vertices + 100, sphere.faces, process=False).export(file_type=suffix))
    for read in (load_mesh, read_points):
        with pytest.raises(ValueError, match=r"single precision \(float32\), which 1e\+05 m from the origin are "
                                             r"7\.8 mm apart"):
            read(far)
    # A glTF is Y-up, front +Z (read back Z-up, front -y: (X, Y, Z) -> (X, -Z, Y)); the others keep their frame.
    home = np.array([100.0, -100.0, 100.0]) if suffix == "glb" else 100.0
    assert np.abs(np.asarray(read_points(near)) - home).max() < 1.5


def test_a_body_far_out_is_written_in_double_precision_or_refused_before_a_file_appears(tmp_path):
    import trimesh

    from jaxbody.data.mesh_io import load_mesh, save_mesh

    sphere = trimesh.creation.icosphere(2)
    v = sphere.vertices + np.array([1e5, -1e5, 3.0])
    for suffix in ("ply", "obj", "off"):
        got, f = load_mesh(save_mesh(tmp_path / f"far.{suffix}", v, sphere.faces))
        assert np.abs(got - v).max() < 1e-6 and (f == sphere.faces).all(), suffix
    assert b"property double x" in (tmp_path / "far.ply").read_bytes()[:300]
    assert b"property float x" in save_mesh(tmp_path / "near.ply", sphere.vertices, sphere.faces).read_bytes()[:300]
    for suffix, article in (("stl", "an STL"), ("glb", "a GLB")):
        with pytest.raises(ValueError, match=f"{article} file stores float32 coordinates, 7.8 mm apart"):
            save_mesh(tmp_path / f"far.{suffix}", v, sphere.faces)
        assert not (tmp_path / f"far.{suffix}").exists()


def test_a_batch_value_out_of_range_or_nan_names_its_row(mini_model):
    from jaxbody.online.prepare import prepare

    model = mini_model
    with pytest.raises(ValueError, match=r"^request 2: chest = 300 mm is outside the plausible range"):
        prepare(model, {"neck": [330, 330, 330], "chest": [900, 900, 300]})
    with pytest.raises(ValueError, match=r"^request 1: neck = nan: a value the request gives must be a number"):
        prepare(model, {"neck": [330, float("nan")], "chest": [900, 900]})
    with pytest.raises(ValueError, match=r"^chest = 300 mm is outside"):  # one person: no row to name
        prepare(model, {"chest": 300})


def test_a_scan_too_large_for_a_body_says_it_may_hold_a_floor():
    from jaxbody.inverse.scan import ScanError, check_scan

    floor = np.random.default_rng(0).uniform([-2, -2, 0], [2, 2, 0.01], size=(5000, 3))
    body = np.random.default_rng(1).normal([0, 0, 0.9], [0.15, 0.1, 0.4], size=(5000, 3))
    with pytest.raises(ScanError, match="4.0 m across, too large for a body alone: if it holds a floor, a wall"):
        check_scan(np.concatenate([floor, body]))


# --- 6. a scan that holds more than the body ---------------------------------------------------------------------


def test_the_not_a_body_refusal_says_the_scan_may_hold_a_floor_or_a_wall(anny_bodies):
    from jaxbody.inverse.is_body import check_is_body
    from jaxbody.inverse.scan import ScanError

    bodies, _, _ = anny_bodies
    v = bodies[0]
    # The body's scan and a box of points around it (a booth, a floor and walls): many fill the body's gaps.
    box = np.random.default_rng(0).uniform(v.min(0), v.max(0), size=(5000, 3))
    with pytest.raises(ScanError, match=r"may hold other things than the body \(a floor, a wall, other objects\): "
                                        "crop them away"):
        check_is_body(None, None, None, v, np.concatenate([v, box]))


# --- 7. the app: Host and Origin against the addresses it serves (DNS rebinding) ---------------------------------


def test_the_host_and_origin_rule():
    from jaxbody.app.origin import host_allowed, origin_allowed

    port = "8080"
    # The rebinding request: a page of evil.example whose name now points at 127.0.0.1. Host and Origin agree.
    assert not host_allowed(f"evil.example:{port}")
    assert not origin_allowed(f"http://evil.example:{port}", f"evil.example:{port}")
    assert not origin_allowed(None, f"evil.example:{port}")  # refused by its Host alone
    # The app's own page, by each of this machine's names.
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"LOCALHOST:{port}", f"[::1]:{port}"):
        assert host_allowed(host) and origin_allowed(f"http://{host}", host)
    assert origin_allowed(None, f"127.0.0.1:{port}")  # not a browser
    # Bound to every network: the LAN address is an IP (no rebinding makes one); a name must be allowed.
    assert origin_allowed(f"http://192.168.1.5:{port}", f"192.168.1.5:{port}", bound="0.0.0.0")
    assert not origin_allowed(f"http://mybox.lan:{port}", f"mybox.lan:{port}", bound="0.0.0.0")
    assert origin_allowed(f"http://mybox.lan:{port}", f"mybox.lan:{port}", bound="mybox.lan")
    # A tunnel to another port (ssh -L 9000:localhost:8080) is still this machine.
    assert origin_allowed("http://localhost:9000", "localhost:9000")
    # A reverse proxy's allowed origin, with the Host it forwards or its own.
    proxy = ("https://proxy.example",)
    assert origin_allowed("https://proxy.example/", f"127.0.0.1:{port}", proxy)
    assert origin_allowed("https://proxy.example", "proxy.example", proxy)
    assert not origin_allowed("https://proxy.example", "proxy.example")  # not allowed: a rebinding name
    # A foreign Origin with the real Host; another port of the same machine; no web origin; no Host.
    assert not origin_allowed("http://evil.example", f"127.0.0.1:{port}")
    assert not origin_allowed(f"http://evil.example:{port}", f"127.0.0.1:{port}", proxy)
    assert not origin_allowed("http://127.0.0.1:9999", f"127.0.0.1:{port}")
    assert not origin_allowed("http://localhost:3000", f"localhost:{port}")
    assert not origin_allowed("null", f"127.0.0.1:{port}")
    assert not origin_allowed(f"http://127.0.0.1:{port}", None)
    assert origin_allowed("http://anything", "evil.example", ("*",))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _status(port: int, host: str, origin: str | None = None, upgrade: bool = True) -> int:
    """The HTTP status the server on ``port`` answers a GET of / (a WebSocket upgrade) with these headers."""
    import viser

    lines = ["GET / HTTP/1.1", f"Host: {host}"]
    if upgrade:
        lines += ["Upgrade: websocket", "Connection: Upgrade", "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==",
                  "Sec-WebSocket-Version: 13", f"Sec-WebSocket-Protocol: viser-v{viser.__version__}"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    with socket.create_connection(("127.0.0.1", port), timeout=20) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        return int(s.recv(4096).split(b" ", 2)[1])


def test_a_rebinding_request_is_refused_before_the_upgrade():
    """End to end on a bare viser server (no model): Host refused with 403, a foreign Origin closed with 1008."""
    import viser
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    from jaxbody.app.origin import POLICY_VIOLATION, guard_origin

    port = _free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        assert guard_origin(server, ("https://proxy.example",))  # the Host check runs before the upgrade
        port = server.get_port()
        evil = f"evil.example:{port}"
        assert _status(port, evil, f"http://{evil}") == 403
        assert _status(port, evil, upgrade=False) == 403  # not even the page
        assert _status(port, f"127.0.0.1:{port}", f"http://127.0.0.1:{port}") == 101
        assert _status(port, f"127.0.0.1:{port}", upgrade=False) == 200
        assert _status(port, "proxy.example", "https://proxy.example") == 101
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"],
                     additional_headers={"Origin": "http://evil.example"}, open_timeout=20) as ws:
            with pytest.raises(ConnectionClosed) as info:
                while True:
                    ws.recv(timeout=20)
        assert info.value.rcvd.code == POLICY_VIOLATION
    finally:
        server.stop()


# --- answered bodies and batch rows (the "accepted and wrong") -------------------------------------------

PHYSICS = ("body mass index", "std from the population", "plausible range", "which no body has")


@pytest.mark.slow
def test_a_lone_weight_never_builds_a_body_outside_the_limits(mini_model):
    """A lone weight (3 kg built a 1.64 m body of BMI 1.1): every answer, re-measured on its own mesh, lies inside
    the refusal limits, or the request is refused saying what put it outside; an ordinary weight is answered."""
    from jaxbody.measurements import MEASUREMENT_NAMES
    from jaxbody.measurements.measure import measure
    from jaxbody.measurements.plausibility import BMI_LIMITS, REFUSE_DISTANCE, distance

    w, h = MEASUREMENT_NAMES.index("weight"), MEASUREMENT_NAMES.index("height")
    answered = []
    for weight in (3.0, 12.0, 20.0, 25.0, 60.0, 300.0, 330.0):
        for exact in (False, True):
            try:
                body = mini_model.reshape({"weight": weight}, exact=exact)
            except ValueError as e:
                assert any(p in str(e) for p in PHYSICS), f"weight {weight}: refused without a reason: {e}"
                continue
            got = np.asarray(measure(mini_model.definition, np.asarray(body.vertices)), np.float64)
            bmi = got[w] / (got[h] / 1000) ** 2
            assert BMI_LIMITS[0] <= bmi <= BMI_LIMITS[1], f"weight {weight}, exact {exact}: BMI {bmi:.1f}"
            assert distance(mini_model.imputer, got)[0] < REFUSE_DISTANCE
            answered.append(weight)
    assert 60.0 in answered


def test_every_far_row_of_a_batch_is_warned_by_its_index(mini_model):
    """The issue's batch: rows 0 and 2 (a neck of 450 mm round a chest of 440) each warned, by index; row 1 (an
    ordinary neck and chest) not. Before, only the farthest row of each pattern was."""
    from jaxbody.measurements import MEASUREMENT_NAMES
    from jaxbody.measurements.plausibility import check_request

    rows = np.full((3, 19), np.nan)
    rows[:, MEASUREMENT_NAMES.index("neck")] = [450, 330, 455]
    rows[:, MEASUREMENT_NAMES.index("chest")] = [440, 900, 445]
    warnings = check_request(mini_model.imputer, rows)
    assert [w.split(":")[0] for w in warnings] == ["request 0", "request 2"], warnings
    assert all("std from the population" in w for w in warnings)
    assert check_request(mini_model.imputer, rows[1:2]) == []
