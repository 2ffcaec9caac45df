"""tools/derive_joint_prior.py: the choice rule of the elbows' and knees' prior study, and the hook it turns."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("derive_joint_prior", ROOT / "tools" / "derive_joint_prior.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_lowest_warp_error_within_the_posed_goal_is_chosen(tool):
    table = {0.02: {"warps": [21.0, 22.0], "posed": [2.1, 2.2]}, 0.2: {"warps": [19.0, 20.0], "posed": [2.6, 2.8]},
             0.5: {"warps": [18.0], "posed": [5.5]}}  # the stiffest reads the warps best but bends no joint
    assert tool.choose(table) == 0.2
    assert tool.choose({0.5: {"warps": [18.0], "posed": [5.5]}}) is None


def test_the_study_turns_the_elbows_and_knees_prior_and_puts_it_back(tool, monkeypatch):
    from jaxbody.inverse import residual
    from jaxbody.inverse.skeleton import anny_skeleton

    seen = []

    class _Refused(Exception):
        pass

    def fake_fit(model, points, faces=None, judge=True, throw=True):  # what the fit would read of the prior, refused
        seen.append(residual.limb_visibility(model, anny_skeleton())[2])
        raise _Refused()

    monkeypatch.setattr(tool, "fit_scan", fake_fit)
    monkeypatch.setattr(tool, "ScanError", _Refused)
    before = residual.JOINT_PRIOR

    class Model:  # what limb_visibility reads: a template and faces
        template = np.random.default_rng(0).normal(size=(13718, 3))
        faces = np.array([[0, 1, 2]])

    out = tool.errors([("warps", "female", Model, None, None, None)], 0.3)
    assert out["refused"] == 1 and residual.JOINT_PRIOR == before  # put back after the study
    names = anny_skeleton().names
    got = dict(zip(names, seen[0]))
    assert got["left knee"] == got["right elbow"] == 0.3 and got["left shoulder"] == residual.POSE_PRIOR
