"""Tests of the joint-error evaluation and the naive baseline (autorig_warp.evaluate).

Order: edge cases of :func:`evaluate` on small hand-made rigs, then bad input,
then the baseline and the file round trips on the bundled bodies.
"""

from __future__ import annotations

import doctest
import importlib
import json

import numpy as np
import pytest

from autorig_warp.data import data_path
from autorig_warp.errors import InputError
from autorig_warp.evaluate import (
    CORE_JOINTS,
    FolderErrors,
    JointErrors,
    canonical_name,
    evaluate,
    evaluate_files,
    evaluate_folder,
    format_report,
    mean_by_joint,
    naive_baseline,
    recorded_height,
)
from autorig_warp.io.mesh import load_mesh
from autorig_warp.io.rig import load_rig, save_rig
from autorig_warp.types import Rig

# the package re-exports the function evaluate(); these tests need the module itself
evaluate_module = importlib.import_module("autorig_warp.evaluate")

BODY = "dev00_male_avg_T"


def chain_rig(names, *, prefix="", offset=(0.0, 0.0, 0.0), units="m") -> Rig:
    """A rig whose joints form one chain, joint i at (0, i/10, 0) + offset."""
    n = len(names)
    positions = np.stack([np.zeros(n), np.arange(n) / 10.0, np.zeros(n)], axis=1) + offset
    return Rig(names=[prefix + s for s in names], parents=np.arange(n) - 1, positions=positions, units=units)


@pytest.fixture(scope="module")
def truth() -> Rig:
    return load_rig(data_path(f"{BODY}.json"))


@pytest.fixture(scope="module")
def template() -> Rig:
    return load_rig(data_path("template_rig.bvh"))


# --------------------------------------------------------------------------
# evaluate: edge cases


def test_identical_rigs_have_zero_error(truth):
    e = evaluate(truth, truth, height=1.8)
    assert isinstance(e, JointErrors)
    assert e.core_mean == 0.0 and e.mean == 0.0 and e.max == 0.0
    assert len(e.core) == 22 and e.core_missing == ()
    assert e.fitted_only == () and e.truth_only == ()
    assert len(e.names) == len(truth)


def test_shift_gives_d_over_height_for_every_joint(truth):
    d, height = np.array([0.03, -0.04, 0.0]), 1.6  # |d| = 0.05
    shifted = truth.replace(positions=truth.positions + d)
    e = evaluate(shifted, truth, height=height)
    want = 0.05 / height * 100
    np.testing.assert_allclose(e.distance, 0.05, atol=1e-12, err_msg="distance of a rigid shift")
    np.testing.assert_allclose(e.percent, want, atol=1e-10, err_msg=f"expected {want}% for every joint")
    assert e.core_mean == pytest.approx(want) and e.max == pytest.approx(want)
    assert e.height_source == "argument"


@pytest.mark.parametrize("fit_prefix", ["mixamorig:", "mixamorig_", "mixamorig1:", ""])
@pytest.mark.parametrize("truth_prefix", ["mixamorig:", "mixamorig_", "mixamorig1:"])
def test_prefix_variants_match(fit_prefix, truth_prefix):
    names = ["Hips", "Spine", "Neck", "Head"]
    e = evaluate(chain_rig(names, prefix=fit_prefix, offset=(0.1, 0, 0)), chain_rig(names, prefix=truth_prefix), height=1.0)
    assert e.names == tuple(names)
    np.testing.assert_allclose(e.percent, 10.0)
    assert e.fitted_only == () and e.truth_only == ()


def test_names_are_case_sensitive_apart_from_the_prefix():
    e = evaluate(chain_rig(["Hips", "spine"]), chain_rig(["mixamorig:Hips", "mixamorig:Spine"]), height=1.0)
    assert e.names == ("Hips",)
    assert e.fitted_only == ("spine",) and e.truth_only == ("mixamorig:Spine",)


def test_missing_core_joints_are_listed_and_left_out_of_the_core_mean(truth):
    keep = [i for i, n in enumerate(truth.names) if canonical_name(n) not in ("LeftHand", "Head")]
    # a rig without the left hand and the head: Head's and LeftHand's children re-parented to their parents
    names = [truth.names[i] for i in keep]
    old_parent = {truth.names[i]: truth.parents[i] for i in range(len(truth))}

    def surviving_parent(name):
        p = old_parent[name]
        while p >= 0 and truth.names[p] not in names:
            p = truth.parents[p]
        return names.index(truth.names[p]) if p >= 0 else -1

    fitted = Rig(
        names=names,
        parents=[surviving_parent(n) for n in names],
        positions=truth.positions[keep] + [0.0, 0.018, 0.0],
        units="m",
    )
    e = evaluate(fitted, truth, height=1.8)
    assert e.core_missing == ("Head", "LeftHand")
    assert len(e.core) == 20
    assert e.core_mean == pytest.approx(1.0), "core mean over the 20 core joints that matched"
    assert set(e.truth_only) == {"mixamorig:Head", "mixamorig:LeftHand"}
    report = format_report(e)
    assert "20/22" in report and "core joints not matched: Head, LeftHand" in report


def test_no_core_joint_gives_nan_core_mean():
    e = evaluate(chain_rig(["Tail1", "Tail2"]), chain_rig(["Tail1", "Tail2"]), height=1.0)
    assert np.isnan(e.core_mean) and e.core_missing == CORE_JOINTS
    assert "n/a" in format_report(e)


def test_default_height_is_the_truth_joint_extent(truth):
    e = evaluate(truth, truth)
    ys = np.concatenate([truth.positions[:, 1], truth.end_sites[np.isfinite(truth.end_sites[:, 1]), 1]])
    assert e.height == pytest.approx(ys.max() - ys.min())
    assert e.height_source == "joint extent"


def test_evaluate_does_not_modify_its_inputs(truth):
    before = truth.positions.copy()
    evaluate(truth.replace(positions=truth.positions + 1.0), truth, height=1.0)
    np.testing.assert_array_equal(truth.positions, before)


# --------------------------------------------------------------------------
# evaluate: bad input


def test_no_matching_joint_raises():
    with pytest.raises(InputError, match="no joint names match"):
        evaluate(chain_rig(["A", "B"]), chain_rig(["mixamorig:Hips", "mixamorig:Spine"]))


@pytest.mark.parametrize("bad", [None, "rig.json", np.zeros((3, 3))])
def test_not_a_rig_raises(bad, truth):
    with pytest.raises(InputError, match="must be a Rig"):
        evaluate(bad, truth)
    with pytest.raises(InputError, match="must be a Rig"):
        evaluate(truth, bad)


@pytest.mark.parametrize("height", [0.0, -1.0, float("nan"), "tall"])
def test_bad_height_raises(height, truth):
    with pytest.raises(InputError, match="height"):
        evaluate(truth, truth, height=height)


def test_prefix_collision_and_unit_mismatch_raise():
    with pytest.raises(InputError, match="same joint 'Hips'"):
        evaluate(chain_rig(["mixamorig:Hips", "Hips"]), chain_rig(["Hips"]))
    with pytest.raises(InputError, match="'cm'"):
        evaluate(chain_rig(["Hips"], units="cm"), chain_rig(["Hips"], units="m"))


# --------------------------------------------------------------------------
# the naive baseline on a bundled body


def test_naive_baseline_on_a_bundled_body(template, truth):
    mesh = load_mesh(data_path(f"{BODY}.ply"))
    template_height = recorded_height(data_path("template_rig.json"))
    assert template_height == pytest.approx(1.696241)
    base = naive_baseline(template, mesh, template_height=template_height)
    assert base.names == template.names and base.roles is not None
    np.testing.assert_array_equal(base.parents, template.parents)

    e = evaluate(base, truth, height=recorded_height(data_path(f"{BODY}.json")))
    assert np.all(np.isfinite(e.percent))
    print(f"\nnaive baseline, {BODY}: core-22 mean {e.core_mean:.3f} %, all {e.mean:.3f} %, max {e.max:.3f} % ({e.max_joint})")
    assert 1.0 < e.core_mean < 6.0, f"core mean {e.core_mean:.2f} % is outside the plausible band 1-6 %"

    # feet on the floor: ankles and toe tips low, the lowest point just above the mesh floor
    floor, height = mesh.bounds[0, 1], mesh.height
    ends = base.end_sites[np.isfinite(base.end_sites[:, 1])]
    lowest = min(base.positions[:, 1].min(), ends[:, 1].min())
    assert 0.0 <= lowest - floor < 0.02 * height, f"lowest point {lowest - floor:.4f} above the floor"
    for side in ("Left", "Right"):
        foot = base.positions[base.index(f"mixamorig:{side}Foot"), 1]
        assert foot - floor < 0.08 * height, f"{side}Foot {foot - floor:.3f} above the floor"
    # centred in x and z
    centre = base.positions.mean(axis=0)
    assert abs(centre[0] - mesh.bounds[:, 0].mean()) < 1e-9 + 0.01 * height
    # height ratio: head-to-foot span scales by mesh height / template height
    span = lambda r: np.ptp(r.positions[:, 1])  # noqa: E731
    assert span(base) / span(template) == pytest.approx(mesh.height / template_height)


def test_naive_baseline_defaults_and_centre_option(template):
    mesh = load_mesh(data_path(f"{BODY}.ply"))
    base = naive_baseline(template, mesh)
    pts = np.concatenate([base.positions, base.end_sites[np.isfinite(base.end_sites[:, 1])]])
    lo, hi = mesh.bounds
    # without template_height: the joints' extent maps onto the mesh's height exactly
    assert pts[:, 1].min() == pytest.approx(lo[1]) and pts[:, 1].max() == pytest.approx(hi[1])
    np.testing.assert_allclose((pts.min(0) + pts.max(0))[[0, 2]] / 2, (lo + hi)[[0, 2]] / 2, atol=1e-12)
    hips = template.index("mixamorig:Hips")
    at_origin = naive_baseline(template, mesh, template_center=template.positions[hips, [0, 2]])
    np.testing.assert_allclose(at_origin.positions[hips, [0, 2]], (lo + hi)[[0, 2]] / 2, atol=1e-12)


def test_naive_baseline_bad_input(template):
    mesh = load_mesh(data_path(f"{BODY}.ply"))
    with pytest.raises(InputError, match="template must be a Rig"):
        naive_baseline("template.bvh", mesh)
    with pytest.raises(InputError, match="mesh must be a Mesh"):
        naive_baseline(template, np.zeros((4, 3)))
    with pytest.raises(InputError, match="positive"):
        naive_baseline(template, mesh, template_height=0.0)
    with pytest.raises(InputError, match="template_center"):
        naive_baseline(template, mesh, template_center=(0.0, 0.0, 0.0))


# --------------------------------------------------------------------------
# files and folders


def test_evaluate_files_round_trip_through_json(tmp_path, truth):
    moved = truth.replace(positions=truth.positions + [0.0, 0.0, 0.01])
    save_rig(moved, tmp_path / "rig.json")
    assert load_rig(tmp_path / "rig.json").names == moved.names
    e = evaluate_files(tmp_path / "rig.json", data_path(f"{BODY}.json"))
    height = json.loads(data_path(f"{BODY}.json").read_text())["height"]
    assert e.height == height and e.height_source == "file" and e.label == BODY
    np.testing.assert_allclose(e.percent, 1.0 / height, rtol=1e-9)
    # the truth as the fit: zero, also through a BVH (names keep their prefix)
    save_rig(truth, tmp_path / "rig.bvh")
    assert evaluate_files(tmp_path / "rig.bvh", data_path(f"{BODY}.json")).max < 1e-9
    # a truth file without "height": the joints' extent
    save_rig(truth, tmp_path / "truth.json")
    assert evaluate_files(tmp_path / "rig.json", tmp_path / "truth.json").height_source == "joint extent"


def test_evaluate_folder_layouts(tmp_path, truth):
    fitted = tmp_path / "fitted"
    (fitted / "dev00_male_avg_T").mkdir(parents=True)
    save_rig(truth.replace(positions=truth.positions + [0.02, 0, 0]), fitted / "dev00_male_avg_T" / "rig.json")
    other = load_rig(data_path("dev01_female_avg_T.json"))
    save_rig(other, fitted / "dev01_female_avg_T.json")
    save_rig(other, fitted / "stranger.json")
    result = evaluate_folder(fitted, data_path())
    assert isinstance(result, FolderErrors)
    assert list(result.bodies) == ["dev00_male_avg_T", "dev01_female_avg_T"]
    assert result.missing == ("dev08_male_avg_A",) and result.unmatched == ("stranger",)
    h = recorded_height(data_path("dev00_male_avg_T.json"))
    assert result.bodies["dev00_male_avg_T"].core_mean == pytest.approx(2.0 / h)
    assert result.core_mean == pytest.approx(1.0 / h)
    per_joint = result.by_joint()
    assert set(per_joint) == set(CORE_JOINTS) and per_joint == mean_by_joint(result.bodies.values())
    report = format_report(result)
    assert "dev00_male_avg_T" in report and "no fitted rig: dev08_male_avg_A" in report
    with pytest.raises(InputError, match="no body has both"):
        evaluate_folder(tmp_path, data_path())
    with pytest.raises(InputError, match="not a folder"):
        evaluate_folder(tmp_path / "nowhere", data_path())


def test_format_report_lists_every_joint_and_the_summary(truth):
    e = evaluate(truth.replace(positions=truth.positions + [0.0, 0.036, 0.0]), truth, height=1.8)
    text = format_report(e)
    assert all(canonical_name(n) in text for n in truth.names)
    assert "core mean" in text and "2.00 %" in text and "22/22" in text
    with pytest.raises(InputError, match="JointErrors"):
        format_report({"Hips": 1.0})


def test_docstring_examples():
    result = doctest.testmod(evaluate_module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 2 and result.failed == 0


def test_role_positions_skip_twist_segments():
    # anny's wrist hangs below a forearm twist joint: the elbow is lowerarm01, not the twist
    from autorig_warp.evaluate import role_positions
    from autorig_warp.io.rig import load_rig

    rig = load_rig(data_path("template_rig.json"), rig="anny")
    pos = role_positions(rig)
    for side, s in (("l", "L"), ("r", "R")):
        assert np.allclose(pos[f"elbow_{side}"], rig.positions[rig.index(f"lowerarm01.{s}")])
        assert np.allclose(pos[f"shoulder_{side}"], rig.positions[rig.index(f"upperarm01.{s}")])
        assert np.allclose(pos[f"knee_{side}"], rig.positions[rig.index(f"lowerleg01.{s}")])
        assert np.allclose(pos[f"hip_{side}"], rig.positions[rig.index(f"upperleg01.{s}")])


def test_role_positions_of_a_foot_on_an_ik_joint():
    # a robot-like rig: each foot hangs from a floor joint (IK), not from its shin; the knee and
    # hip are its shin and thigh by name, not the floor joint above the foot
    from autorig_warp.evaluate import role_positions

    names = ["Bone", "Body", "Hips", "Torso", "Head", "UpperArm.L", "LowerArm.L", "Hand.L",
             "UpperArm.R", "LowerArm.R", "Hand.R", "UpperLeg.L", "LowerLeg.L", "UpperLeg.R", "LowerLeg.R",
             "Foot.L", "Foot.R"]
    parent = {"Bone": None, "Body": "Bone", "Hips": "Body", "Torso": "Hips", "Head": "Torso",
              "UpperArm.L": "Torso", "LowerArm.L": "UpperArm.L", "Hand.L": "LowerArm.L",
              "UpperArm.R": "Torso", "LowerArm.R": "UpperArm.R", "Hand.R": "LowerArm.R",
              "UpperLeg.L": "Body", "LowerLeg.L": "UpperLeg.L", "UpperLeg.R": "Body", "LowerLeg.R": "UpperLeg.R",
              "Foot.L": "Bone", "Foot.R": "Bone"}
    x = {"L": 1.0, "R": -1.0}
    pos = {"Bone": (0, 0, 0), "Body": (0, 9, 0), "Hips": (0, 10, 0), "Torso": (0, 13, 0), "Head": (0, 16, 0)}
    for s in "LR":
        pos.update({f"UpperArm.{s}": (2 * x[s], 14, 0), f"LowerArm.{s}": (5 * x[s], 14, 0), f"Hand.{s}": (8 * x[s], 14, 0),
                    f"UpperLeg.{s}": (x[s], 9, 0), f"LowerLeg.{s}": (x[s], 5, 0), f"Foot.{s}": (x[s], 1, 0)})
    rig = Rig(names=names, parents=np.array([-1 if parent[n] is None else names.index(parent[n]) for n in names]),
              positions=np.array([pos[n] for n in names], float), units="m")
    got = role_positions(rig)
    for side, s in (("l", "L"), ("r", "R")):
        assert np.allclose(got[f"knee_{side}"], pos[f"LowerLeg.{s}"])
        assert np.allclose(got[f"hip_{side}"], pos[f"UpperLeg.{s}"])
        assert np.allclose(got[f"elbow_{side}"], pos[f"LowerArm.{s}"])
