"""The is-body thresholds: how tools/derive_scan_thresholds.py chooses and checks them, the gap share, fit_scan's
unjudged fit, and the smooth warps the choice (and docs/inverse_spring.md) scans."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    path = ROOT / "tools" / "derive_scan_thresholds.py"
    spec = importlib.util.spec_from_file_location("derive_scan_thresholds", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _body(gap, margin, vertex_mm=None, seen=0.5, spread=None):
    if spread is None:  # a wrong placement (over FAILED_MM) leaves more of people's spread
        spread = 0.2 if vertex_mm is not None and vertex_mm > 20.0 else 0.05
    r = {"group": "Anny body", "sex": "female", "kind": "whole", "gap": gap, "margin": margin, "seen": seen,
         "distance": 5.0, "spread": spread}
    return r if vertex_mm is None else r | {"vertex_mm": vertex_mm, "vertex_median_mm": vertex_mm}


def _shape(gap, margin=3.0, distance=10.0, seen=0.5, spread=0.05):
    return {"group": "box (not a body)", "sex": "male", "kind": "whole", "gap": gap, "margin": margin, "seen": seen,
            "distance": distance, "spread": spread}


def test_gap_threshold_lies_between_bodies_and_shapes(tool):
    records = [_body(0.001, 3.0, 2.0), _body(0.004, 2.0, 3.0), _shape(0.016), _shape(0.2),
               {"group": "ellipsoid (not a body)", "sex": "male", "kind": "whole", "refused": "does not fit"}]
    gap, least, most, how = tool.choose(records)
    assert gap == pytest.approx(np.sqrt(0.004 * 0.016))  # the geometric mean of the largest body, smallest shape
    assert least == 2.0  # no body placed wrongly: the smallest margin of a fitted body, rounded down
    assert most == 0.05  # nor a spread: the largest of a fitted body, rounded up
    assert how.startswith("separated (of the scans the placement and spread rules let through)")


def test_overlapping_gap_shares_misjudge_the_fewest(tool):
    bodies = [_body(g, 3.0) for g in (0.001, 0.002, 0.003, 0.05)]  # one body reads as much as the shapes
    shapes = [_shape(g) for g in (0.02, 0.03, 0.04)]
    gap, _, _, how = tool.choose(bodies + shapes)
    assert gap == pytest.approx(np.sqrt(0.003 * 0.02))  # one body refused, no shape accepted: the fewest mistakes
    assert how.startswith("overlapping") and "(1 of 7; 1 of them bodies)" in how
    # A band of equal cuts: its geometric middle, not its lowest end (a margin for the bodies below it).
    wide = [_body(g, 3.0) for g in (0.001, 0.01)] + [_shape(g) for g in (0.002, 0.04, 0.05)]
    assert tool.choose(wide)[0] == pytest.approx(np.sqrt(0.01 * 0.04))
    counts = tool.verdicts(bodies + shapes, gap, ("margin", 1.0))
    assert counts["of those, refused as no body (gaps)"] == 1 and counts["of those, let through by the gap rule"] == 0


def test_the_placement_margin_refuses_every_wrongly_placed_body(tool):
    records = [_body(0.0, 1.05, 900.0), _body(0.0, 1.2, 3.0), _body(0.0, 1.4, 1100.0), _body(0.0, 2.0, 2.0),
               _body(0.0, 2.5, 2.0), _body(0.0, 3.0, 2.0), _body(0.0, 4.0, 2.0), _shape(0.3)]
    gap, least, _, _ = tool.choose(records)
    assert least == pytest.approx(1.70)  # midway from the largest margin of a fit over FAILED_MM off to the next
    counts = tool.verdicts(records, gap, ("margin", least))
    assert counts["bodies placed wrongly (Anny bodies, over 20 mm at the median)"] == 2
    assert counts["of those, accepted by every rule"] == 0
    assert counts["bodies not placed wrongly"] == 5
    assert counts["of those, refused by the placement rule"] == 1  # the placed strip at 1.2 goes with the wrong ones
    assert tool.choose(records[2:])[1] == pytest.approx(1.70)  # 1.4 the largest: (1.4 + 2.0) / 2


def test_the_hand_set_reference_judges_the_seen_share(tool):
    """The check split's reference column is the former rule: a share of the surface seen, not the margin."""
    records = [_body(0.0, 3.0, 2.0, seen=0.2), _body(0.0, 1.1, 2.0, seen=0.9), _shape(0.001, margin=1.0, seen=0.9)]
    hand = tool.verdicts(records, 0.025, ("seen", 0.3))
    chosen = tool.verdicts(records, 0.025, ("margin", 1.5))
    assert hand["of those, refused by the placement rule"] == chosen["of those, refused by the placement rule"] == 1
    assert hand["of those, accepted by every rule as bodies"] == 1  # the shape, seen 90 %
    assert chosen["of those, refused by the placement rule (shapes)"] == 1
    assert chosen["of those, accepted by every rule as bodies"] == 0


def test_the_gap_threshold_judges_only_what_the_placement_rule_lets_through(tool):
    strip = _body(0.03, 1.1, 900.0)  # placed wrongly, and filling the fitted body's gaps
    records = [strip, _body(0.002, 3.0, 2.0), _body(0.001, 2.0, 3.0), _shape(0.02), _shape(0.01, margin=1.2)]
    gap, least, _, _ = tool.choose(records)
    assert least == pytest.approx(1.55)  # (1.1 + 2.0) / 2
    assert gap == pytest.approx(np.sqrt(0.002 * 0.02))  # the strip and the ill-placed shape left to the margin


def test_where_the_other_rules_refuse_every_shape_the_gap_is_set_with_headroom_above_the_bodies(tool):
    records = [_body(0.0, 1.1, 900.0), _body(0.002, 3.0, 2.0), _body(0.006, 3.0, 2.0),
               _shape(0.004, margin=1.01), _shape(0.05, margin=1.0), _shape(0.001, spread=0.4)]
    gap, least, most, how = tool.choose(records)
    assert least == pytest.approx(2.05) and most == pytest.approx(0.125)  # (0.2 + 0.05) / 2
    # Not in the shapes' band (0.004 overlaps the bodies): twice the largest body's share, refusing no body.
    assert gap == pytest.approx(tool.GAP_HEADROOM * 0.006) and how.startswith("above the bodies")
    counts = tool.verdicts(records, gap, ("margin", least), most)
    assert counts["of those, refused as no body (gaps)"] == 0
    assert counts["of those, accepted by every rule as bodies"] == 0  # each shape refused by another rule
    assert counts["of those, refused by the spread rule (shapes)"] == 1
    with pytest.raises(SystemExit, match="no threshold above it"):
        tool.choose([_body(0.0, 3.0, 2.0), _shape(0.02, margin=1.0)])  # no body's share to set it above


def test_the_spread_rule_refuses_every_wrongly_placed_body(tool):
    """Mirrored margin: midway between the smallest spread of a wrongly placed body and the largest below it of a
    body not placed wrongly, rounded down to a thousandth but never below that body."""
    strip = _body(0.0, 1.6, 900.0, spread=0.16)  # placed wrongly, yet with a margin a body placed rightly reads
    records = [strip, _body(0.0, 1.5, 2.0, spread=0.12), _body(0.0, 3.0, 2.0, spread=0.06),
               _body(0.0, 1.9, 2.0, spread=0.08), _body(0.0, 3.0, 2.0, spread=0.07), _shape(0.3)]
    gap, least, most, _ = tool.choose(records)
    assert most == pytest.approx(0.14)  # (0.16 + 0.12) / 2
    assert least == pytest.approx(1.75)  # the margin refuses the strip too, and the body at 1.5 with it
    counts = tool.verdicts(records, gap, ("margin", 1.4), most)  # a margin that lets the strip through
    assert counts["of those, refused by the spread rule (wrongly placed)"] == 1
    assert counts["of those, accepted by every rule"] == 0 and counts["of those, refused by the spread rule"] == 0
    assert tool._choose_spread([_body(0.0, 1.1, 900.0, spread=0.1005), _body(0.0, 3.0, 2.0, spread=0.1)]) == 0.1
    with pytest.raises(SystemExit, match="spread left cannot tell"):
        tool.choose([_body(0.0, 1.1, 900.0, spread=0.05), _body(0.0, 3.0, 2.0, spread=0.1),
                     _body(0.0, 3.0, 2.0, spread=0.2), _body(0.0, 3.0, 2.0, spread=0.03), _shape(0.3)])
    with pytest.raises(SystemExit, match="read no spread"):
        tool.choose([_body(0.0, 3.0, 2.0, spread=float("nan")), _shape(0.3)])


def test_a_posed_body_is_judged_for_its_placement_and_a_spring_one_is_not(tool):
    """The fit poses shoulders, elbows, hips and knees: a posed Anny body completed centimetres off at the median
    was placed wrongly, as a standing one; a SPRING mesh has no vertex-to-vertex truth."""
    posed = _body(0.0, 1.5, 30.0) | {"group": "Anny body, elbows bent 30 deg"}
    assert tool._failed(posed) and not tool._failed(posed | {"vertex_median_mm": 4.0})
    spring = {k: v for k, v in _body(0.0, 1.5).items() if k != "vertex_median_mm"} | {"group": "SPRING mean, warped"}
    assert not tool._failed(spring)
    _, least, _, _ = tool.choose([posed, _body(0.0, 2.0, 2.0), _shape(0.2)])
    assert least == pytest.approx((1.5 + 2.0) / 2)  # midway between the wrongly placed posed body and the next


def test_a_fit_missing_its_arms_is_not_a_wrong_placement(tool):
    arms_off = _body(0.0, 3.0) | {"vertex_mm": 25.0, "vertex_median_mm": 4.0}  # arms left to the prior
    assert not tool._failed(arms_off) and tool._failed(_body(0.0, 1.1) | {"vertex_median_mm": 300.0})


def test_verdicts_apply_the_refusal_distance(tool):
    from jaxbody.measurements.plausibility import REFUSE_DISTANCE

    records = [_body(0.0, 3.0, 2.0), _shape(0.001, distance=REFUSE_DISTANCE + 1), _shape(0.001, distance=1.0)]
    counts = tool.verdicts(records, 0.01, ("margin", 1.5))
    assert counts["of those, let through by the gap rule"] == 2
    assert counts["of those, accepted by every rule as bodies"] == 1
    assert tool._accepted_shapes(records, 0.01, ("margin", 1.5)) == "box, whole (male model)"


def test_choose_needs_bodies_and_shapes(tool):
    with pytest.raises(SystemExit, match="nothing to set the gap threshold on"):
        tool.choose([_body(0.0, 3.0)])
    with pytest.raises(SystemExit, match="no body rightly"):
        tool.choose([_body(0.0, 1.0, 900.0), _shape(0.1)])


def test_choose_gives_up_where_the_margins_cannot_tell(tool):
    # A whole scan placed wrongly yet clearly: refusing below its margin would refuse most bodies placed rightly.
    with pytest.raises(SystemExit, match="placement margin cannot tell"):
        tool.choose([_body(0.0, 3.5, 500.0), _body(0.0, 2.0, 2.0), _body(0.0, 3.0, 2.0), _shape(0.1)])
    with pytest.raises(SystemExit, match="cannot tell bodies from shapes"):
        tool.choose([_body(0.0, 3.0, 2.0), _shape(0.0)])


@pytest.mark.parametrize("name", ["ellipsoid", "box", "cylinder"])
def test_shapes_are_person_sized_and_finely_meshed(tool, name):
    v, f = tool.shape_mesh(name, np.random.default_rng(3))
    size = np.ptp(v, axis=0)
    assert 0.2 <= size[1] <= size[0] + 0.15 and 0.30 - 1e-9 <= size[0] <= 0.55 + 1e-9 and 1.5 <= size[2] <= 1.9
    assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    edges = np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=-1)
    assert edges.max() <= 0.03 + 1e-9


def _tube(n=64, rings=60, radius=0.15, height=1.7):
    """A closed standing tube (V, 3), faces (F, 3): rings of n vertices, capped."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    z = np.linspace(0, height, rings)
    v = np.column_stack([np.tile(radius * np.cos(a), rings), np.tile(radius * np.sin(a), rings), np.repeat(z, n)])
    f = []
    for r in range(rings - 1):
        for i in range(n):
            j = (i + 1) % n
            a0, a1, b0, b1 = r * n + i, r * n + j, (r + 1) * n + i, (r + 1) * n + j
            f += [[a0, a1, b1], [a0, b1, b0]]
    v = np.vstack([v, [[0, 0, 0], [0, 0, height]]])
    bottom, top = len(v) - 2, len(v) - 1
    f += [[bottom, (i + 1) % n, i] for i in range(n)]
    f += [[top, (rings - 1) * n + i, (rings - 1) * n + (i + 1) % n] for i in range(n)]
    return v, np.array(f)


def test_taller_and_slimmer_keeps_the_volume():
    import trimesh

    from jaxbody.evaluation.warps import warp

    v, f = _tube()
    out = warp(v, "taller and slimmer", np.random.default_rng(0))
    s = np.ptp(out[:, 2]) / np.ptp(v[:, 2])
    assert 1.02 <= s <= 1.05
    before, after = trimesh.Trimesh(v, f, process=False), trimesh.Trimesh(out, f, process=False)
    assert after.volume == pytest.approx(before.volume, rel=1e-9)  # stretched by s, narrowed by 1/sqrt(s)


def test_a_fuller_belly_moves_only_forward_and_only_the_belly():
    from jaxbody.evaluation.warps import warp

    v, f = _tube()
    v[v[:, 2] < 0.05, 1] -= 0.05 * (v[v[:, 2] < 0.05, 1] < 0)  # toes: the front is -y, as jaxbody's bodies face
    out = warp(v, "fuller belly", np.random.default_rng(0))
    moved = np.linalg.norm(out - v, axis=1) > 1e-4
    assert moved.any() and (out[moved, 1] < v[moved, 1]).all()  # forward (-y)
    h = v[moved, 2] / 1.7
    assert h.min() > 0.3 and h.max() < 0.85  # round the belly's height (0.58 of the body)
    np.testing.assert_allclose(out[:, 2], v[:, 2])


def test_gap_share_of_a_known_cloud():
    import trimesh
    from scipy.spatial import Delaunay

    from jaxbody.inverse.is_body import GAP_DISTANCE, gap_share

    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.5).vertices
    rng = np.random.default_rng(0)
    centre = rng.normal(size=(100, 3)) * 0.05  # inside the hull, far from the surface: in its gaps
    surface = ball[rng.choice(len(ball), 300)] * (1 + rng.normal(size=(300, 1)) * 0.002)
    outside = ball[rng.choice(len(ball), 100)] * 4.0  # far, but outside the hull
    points = np.concatenate([centre, surface, outside])
    assert gap_share(points, ball) == pytest.approx(100 / 500)
    assert gap_share(surface, ball) == 0.0
    # Against the plain definition (every point located in the hull, then the far ones kept).
    cloud = rng.uniform(-0.6, 0.6, size=(2000, 3))
    inside = Delaunay(ball[::3]).find_simplex(cloud) >= 0
    far = np.min(np.linalg.norm(cloud[:, None] - ball[None], axis=-1), axis=1) > GAP_DISTANCE
    assert gap_share(cloud, ball) == pytest.approx(np.mean(inside & far))


@pytest.mark.slow
def test_an_unjudged_fit_says_what_the_checks_judge(mini_model):
    """judge=False returns the fit the checks see; judged, the same scan is refused exactly when its figures
    cross a threshold, and otherwise answered with the same figures."""
    from jaxbody.errors import ScanError
    from jaxbody.inverse import is_body
    from jaxbody.inverse.fit import fit_scan
    from jaxbody.measurements.plausibility import REFUSE_DISTANCE

    rng = np.random.default_rng(0)
    p = rng.normal(size=(4000, 3))
    p = p / np.linalg.norm(p, axis=1, keepdims=True) * [0.2, 0.12, 0.85] + [0, 0, 0.85]  # a body-sized ellipsoid
    fit = fit_scan(mini_model, p, judge=False, throw=False)
    assert 0.0 <= fit.gap_share <= 1.0 and 0.0 <= fit.seen_share <= 1.0 and fit.body_distance >= 0.0
    assert fit.placement_margin >= 1.0  # the second-best placement's cost over the best's
    assert 0.0 <= fit.spread_left <= 1.0 + 1e-9
    unplaced = fit.placement_margin < is_body.MIN_PLACEMENT_MARGIN
    unmeasured = fit.spread_left > is_body.MAX_SPREAD_LEFT
    refused = (unplaced or unmeasured or fit.gap_share > is_body.MAX_GAP_SHARE
               or fit.body_distance > REFUSE_DISTANCE)
    if refused:  # judged in the order the thresholds are chosen in: the placement, the spread, then gaps
        why = ("does not tell where the body stands" if unplaced else
               "does not measure the body" if unmeasured else "not a body")
        with pytest.raises(ScanError, match=why):
            fit_scan(mini_model, p, throw=False)
    else:
        judged = fit_scan(mini_model, p, throw=False)
        assert ((judged.gap_share, judged.placement_margin, judged.spread_left)
                == (fit.gap_share, fit.placement_margin, fit.spread_left))


def test_the_thresholds_fit_scan_reads_are_the_tools_choice_written_and_read_back(tool, tmp_path):
    """The tool writes what is_body reads (a round trip); the shipped file is what the package uses."""
    import json

    from jaxbody.inverse import is_body

    path = tmp_path / "t.json"
    tool.write_thresholds(path, 0.0123, 1.57, 0.14, "separated", 500, 3)
    assert is_body.read_thresholds(path) == (0.0123, 1.57, 0.14)
    assert json.loads(path.read_text())["chosen_on_seed"] == 500
    from importlib import resources

    shipped = resources.files("jaxbody.inverse").joinpath("scan_thresholds.json")
    assert shipped.is_file()  # package data: what an installed wheel reads
    data = json.loads(shipped.read_text())
    assert (is_body.MAX_GAP_SHARE, is_body.MIN_PLACEMENT_MARGIN, is_body.MAX_SPREAD_LEFT) == (
        data["max_gap_share"], data["min_placement_margin"], data["max_spread_left"])
    assert 0.0 < is_body.MAX_GAP_SHARE < 0.1 and 1.0 <= is_body.MIN_PLACEMENT_MARGIN < 10.0
    assert 0.0 < is_body.MAX_SPREAD_LEFT < 0.5


def test_without_a_thresholds_file_the_fit_refuses_but_the_tool_that_writes_it_runs(tool, tmp_path, monkeypatch):
    """The file is read on first use, not on import: with it missing, judging a scan says how to restore it, and
    the tool (which imports the fit) still loads and writes a new one."""
    import importlib.util

    from jaxbody.inverse import is_body

    missing = tmp_path / "missing.json"
    monkeypatch.setattr(is_body, "THRESHOLDS_FILE", missing)
    is_body._shipped.cache_clear()
    try:
        with pytest.raises(ValueError, match="is missing: restore it"):
            is_body.check_placed(2.0)
        with pytest.raises(ValueError, match="is missing"):
            is_body.MIN_PLACEMENT_MARGIN  # noqa: B018
        spec = importlib.util.spec_from_file_location("derive_again", ROOT / "tools" / "derive_scan_thresholds.py")
        spec.loader.exec_module(importlib.util.module_from_spec(spec))  # imports fit_scan and is_body: no read
        tool.write_thresholds(missing, 0.02, 1.5, 0.2, "separated", 1, 1)
        is_body._shipped.cache_clear()
        assert (is_body.MAX_GAP_SHARE, is_body.MIN_PLACEMENT_MARGIN, is_body.MAX_SPREAD_LEFT) == (0.02, 1.5, 0.2)
    finally:
        monkeypatch.undo()
        is_body._shipped.cache_clear()


def _t(gap, margin, spread):
    return f'{{"max_gap_share": {gap}, "min_placement_margin": {margin}, "max_spread_left": {spread}}}'


@pytest.mark.parametrize("text, why", [(None, "is missing"), ("dir", "could not be read"),
                                       ("{not json", "JSONDecodeError"),
                                       ('{"min_seen": 0.3}', "KeyError"), ('[0.02, 0.3]', "TypeError"),
                                       ('{"max_gap_share": 0.02, "min_seen": 0.3}', "KeyError"),
                                       ('{"max_gap_share": 0.02, "min_placement_margin": 1.5}', "KeyError"),
                                       (_t('"x"', 1.5, 0.1), "ValueError"), (_t(2.5, 1.5, 0.1), "outside \\(0, 1\\)"),
                                       (_t(0.02, 0.5, 0.1), "not a finite ratio"),
                                       (_t(0.02, 1.0, 0.1), "not a finite ratio"),
                                       (_t(0.02, "Infinity", 0.1), "not a finite ratio"),
                                       (_t(0.02, "NaN", 0.1), "not a finite ratio"),
                                       (_t(0.02, "true", 0.1), "TypeError"), (_t(0.02, 1.5, "true"), "TypeError"),
                                       (_t(0.02, 1.5, 1.0), "spread left outside"),
                                       (_t(0.02, 1.5, 0.0), "spread left outside"),
                                       (_t(0.02, 1.5, "NaN"), "spread left outside")])
def test_a_bad_thresholds_file_is_refused_with_the_remedy(tmp_path, text, why):
    from jaxbody.inverse import is_body

    path = tmp_path / "t.json"
    if text == "dir":
        path.mkdir()
    elif text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match=why) as e:
        is_body.read_thresholds(path)
    assert "git checkout jaxbody/inverse/scan_thresholds.json" in str(e.value)
