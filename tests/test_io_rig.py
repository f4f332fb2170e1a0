"""Tests of autorig_warp.io.bvh and autorig_warp.io.rig: format errors with
their messages first, then the rest pose, round-trips and the bundled rigs."""

import json
import os

import numpy as np
import pytest

from autorig_warp.data import data_path
from autorig_warp.errors import InputError
from autorig_warp.io.bvh import format_bvh, parse_bvh, read_bvh
from autorig_warp.io.rig import load_rig, rig_to_json, save_rig
from autorig_warp.types import Rig

SMALL = """HIERARCHY
ROOT mixamorig:Hips
{
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Left Arm
  {
    OFFSET 0.5 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -1 0
    }
  }
  JOINT mixamorig:Spine
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Neck {
      OFFSET 0 0.25 0.125
      CHANNELS 3 Zrotation Xrotation Yrotation
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 4 5 6 7 8 9 10 11 12 13 14 15
"""


def _bvh_error(text):
    with pytest.raises(InputError) as err:
        parse_bvh(text, name="t.bvh")
    return str(err.value)


def _replace(old, new, text=SMALL):
    assert old in text
    return text.replace(old, new, 1)


# ---------------------------------------------------------------------------
# BVH format errors, each with the line it is on


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "t.bvh: file ends early, expected HIERARCHY"),
        ("\n\n", "t.bvh: file ends early, expected HIERARCHY"),
        ("MOTION\n", "t.bvh, line 1: expected HIERARCHY, got 'MOTION'"),
        ("HIERARCHY\nJOINT a\n", "t.bvh, line 2: expected ROOT, got 'JOINT'"),
        ("HIERARCHY\nROOT\n{\n", "t.bvh, line 2: ROOT without a joint name"),
        (_replace("  OFFSET 1 2 3", "  OFFSET 1 2"), "t.bvh, line 4: joint 'mixamorig:Hips' needs 'OFFSET x y z', got 'OFFSET 1 2'"),
        (_replace("OFFSET 0.5 0 0", "OFFSET 0.5 x 0"), "t.bvh, line 8: OFFSET values of 'Left Arm' must be numbers, got '0.5 x 0'"),
        (_replace("OFFSET 0.5 0 0", "OFFSET 0.5 nan 0"), "t.bvh, line 8: OFFSET values of 'Left Arm' must be finite, got '0.5 nan 0'"),
        (_replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 2 Zrotation Xrotation Yrotation"),
         "t.bvh, line 9: joint 'Left Arm' declares 2 CHANNELS but lists 3: 'Zrotation Xrotation Yrotation'"),
        (_replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS three Zrotation"),
         "t.bvh, line 9: CHANNELS count of 'Left Arm' must be an integer, got 'three'"),
        (_replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation Wrotation"),
         "t.bvh, line 9: joint 'Left Arm' has unknown channels ['Wrotation']"),
        (_replace("    OFFSET 0.5 0 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n", "    OFFSET 0.5 0 0\n"),
         "t.bvh, line 9: joint 'Left Arm' needs 'CHANNELS n ...', got 'End Site'"),
        (_replace("JOINT Left Arm\n  {", "JOINT Left Arm\n  ("), "t.bvh, line 7: expected '{', got '('"),
        (_replace("JOINT Neck {", "JOINT Left Arm {"), "t.bvh, line 19: joint name 'Left Arm' is used twice; names must be unique"),
        (_replace("    End Site\n", "    End Site\n    {\n      OFFSET 0 1 0\n    }\n    End Site\n"),
         "t.bvh, line 14: joint 'Left Arm' has a second End Site"),
        (_replace("    End Site", "    End Sight"), "t.bvh, line 10: expected 'End Site', got 'End Sight'"),
        (_replace("      OFFSET 0 -1 0", "      OFFSET 0 -1"), "t.bvh, line 12: End Site needs 'OFFSET x y z', got 'OFFSET 0 -1'"),
        (_replace("  JOINT mixamorig:Spine", "  BONE mixamorig:Spine"),
         "t.bvh, line 15: expected JOINT, End Site or '}', got 'BONE mixamorig:Spine'"),
        (SMALL.split("MOTION")[0].rsplit("}", 1)[0], "t.bvh: file ends early, expected '}' closing joint 'mixamorig:Hips'"),
        (_replace("MOTION", "ROOT Other\n{\n}\nMOTION"), "t.bvh, line 25: a second ROOT 'Other': expected one hierarchy (one root)"),
        (_replace("MOTION\n", ""), "t.bvh, line 25: expected MOTION after the hierarchy, got 'Frames: 2'"),
        (_replace("MOTION", "MOTION data"), "t.bvh, line 25: expected MOTION after the hierarchy, got 'MOTION data'"),
        (_replace("Frames: 2", "Frames 2"), "t.bvh, line 26: expected 'Frames: n', got 'Frames 2'"),
        (_replace("Frames: 2", "Frames: two"), "t.bvh, line 26: the frame count must be an integer, got 'two'"),
        (_replace("Frames: 2", "Frames: -1"), "t.bvh, line 26: the frame count must be >= 0, got -1"),
        (_replace("Frame Time: 0.0333333", "FrameTime: 0.03"), "t.bvh, line 27: expected 'Frame Time: t', got 'FrameTime: 0.03'"),
        (_replace("Frame Time: 0.0333333", "Frame Time: -1"), "t.bvh, line 27: Frame Time must be >= 0, got -1.0"),
        (_replace("Frames: 2", "Frames: 3"), "t.bvh: MOTION declares 3 frames but has 2"),
        (_replace("Frames: 2", "Frames: 1"), "t.bvh, line 29: more frame lines than the 1 that 'Frames:' declares"),
        (_replace("1 2 3 4 5 6 7 8 9 10 11 12 13 14 15", "1 2 3 4 5 6 7 8 9 10 11 12 13 14"),
         "t.bvh, line 29: frame 2 has 14 values, expected 15 (one per channel)"),
        (_replace("1 2 3 4 5 6 7 8 9 10 11 12 13 14 15", "1 2 3 4 5 6 7 8 9 10 11 12 13 14 x"),
         "t.bvh, line 29: frame 2 values must be numbers, got '1 2 3 4 5 6 7 8 9 10 11 12 13 14 x'"),
    ],
)
def test_bvh_errors(text, message):
    assert _bvh_error(text).startswith(message)


def test_read_bvh_missing_and_not_a_file(tmp_path):
    with pytest.raises(InputError, match=r"nope\.bvh: no such file"):
        read_bvh(tmp_path / "nope.bvh")
    with pytest.raises(InputError, match=r"dir\.bvh: not a file"):
        (tmp_path / "dir.bvh").mkdir()
        read_bvh(tmp_path / "dir.bvh")


def test_read_bvh_binary_garbage(tmp_path):
    path = tmp_path / "bin.bvh"
    path.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(InputError, match=r"bin\.bvh: cannot read as a BVH text file"):
        read_bvh(path)


# ---------------------------------------------------------------------------
# BVH rest pose


def test_bvh_rest_pose_is_cumulative_offsets():
    rig = parse_bvh(SMALL)
    assert rig.names == ("mixamorig:Hips", "Left Arm", "mixamorig:Spine", "Neck")
    np.testing.assert_array_equal(rig.parents, [-1, 0, 0, 2])
    np.testing.assert_allclose(rig.positions, [[1, 2, 3], [1.5, 2, 3], [1, 3, 3], [1, 3.25, 3.125]])
    np.testing.assert_allclose(rig.end_sites[1], [1.5, 1, 3])
    assert np.isnan(rig.end_sites[[0, 2, 3]]).all()
    assert rig.channels[0] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    assert rig.units == "" and rig.roles is None


def test_bvh_without_motion_and_case_of_channels():
    text = "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 xposition YPOSITION Zposition\n}\n"
    rig = parse_bvh(text)
    assert rig.channels == (("Xposition", "Yposition", "Zposition"),)


def test_bvh_zero_channels_and_zero_frames():
    text = "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 0\n}\nMOTION\nFrames: 0\nFrame Time: 0.04\n"
    assert parse_bvh(text).channels == ((),)
    assert _bvh_error(text + "1 2\n") == "t.bvh, line 10: the hierarchy has no channels, but a frame lists values: '1 2'"


def test_bvh_round_trip_template(tmp_path):
    rig = read_bvh(data_path("template_rig.bvh"))
    assert len(rig) == 52 and rig.names[0] == "mixamorig:Hips"
    path = save_rig(rig, tmp_path / "again.bvh")
    back = read_bvh(path)
    assert back.names == rig.names and back.channels == rig.channels
    np.testing.assert_array_equal(back.parents, rig.parents)
    np.testing.assert_allclose(back.positions, rig.positions, atol=1e-9, rtol=0)
    np.testing.assert_allclose(back.end_sites, rig.end_sites, atol=1e-9, rtol=0)
    # and the text is stable: writing what was read gives the same file
    assert format_bvh(back) == path.read_text()


def test_bvh_write_reorders_depth_first_and_keeps_every_value():
    # parents-first but not depth-first: a-b-c, a-d, b-e
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(5, 3)) * 1e3
    rig = Rig(names=["a", "b", "d", "c", "e"], parents=[-1, 0, 0, 1, 1], positions=pos)
    back = parse_bvh(format_bvh(rig))
    assert back.names == ("a", "b", "c", "e", "d")
    for i, name in enumerate(back.names):
        np.testing.assert_allclose(back.positions[i], pos[rig.index(name)], atol=1e-9, rtol=0)


def test_bvh_motion_is_one_frame_of_zeros():
    rig = read_bvh(data_path("template_rig.bvh"))
    text = format_bvh(rig)
    tail = text.split("MOTION\n")[1].splitlines()
    assert tail[0] == "Frames: 1" and tail[1].startswith("Frame Time: ")
    assert tail[2].split() == ["0"] * sum(len(c) for c in rig.channels)


@pytest.mark.parametrize("bad", ["", " a", "a\nb", "x {"])
def test_bvh_write_rejects_names_it_cannot_hold(bad):
    rig = Rig(names=["root", bad], parents=[-1, 0], positions=np.zeros((2, 3)))
    with pytest.raises(InputError, match="cannot be written to BVH"):
        format_bvh(rig)


# ---------------------------------------------------------------------------
# JSON rigs


def _write_json(tmp_path, data, name="rig.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def _joint(name, parent, position, **extra):
    return {"name": name, "parent": parent, "position": position, **extra}


@pytest.mark.parametrize(
    "data, message",
    [
        ("{not json", "rig.json: invalid JSON at line 1, column 2: Expecting property name enclosed in double quotes"),
        ([1, 2], "rig.json: expected a JSON object with a 'joints' list, got a list"),
        ({"units": "m"}, "rig.json: 'joints' must be a non-empty list of joints, got NoneType"),
        ({"joints": []}, "rig.json: 'joints' must be a non-empty list of joints, got list"),
        ({"joints": [3]}, "rig.json: 'joints'[0] must be an object with name, parent, position; got int"),
        ({"joints": [{"parent": None, "position": [0, 0, 0]}]}, "rig.json: 'joints'[0]: 'name' must be a non-empty string, got None"),
        ({"joints": [_joint("a", None, [0, 0])]}, "rig.json: 'joints'[0] ('a'): 'position' must be 3 finite numbers [x, y, z], got [0, 0]"),
        ({"joints": [_joint("a", None, [0, "1", 0])]}, "'position' must be 3 finite numbers [x, y, z], got [0, '1', 0]"),
        ({"joints": [{"name": "a", "parent": None}]}, "rig.json: 'joints'[0] ('a'): missing 'position' [x, y, z]"),
        ({"joints": [_joint("a", 0, [0, 0, 0])]}, "rig.json: 'joints'[0] ('a'): 'parent' must be a joint name or null, got 0"),
        ({"joints": [_joint("a", None, [0, 0, 0]), _joint("a", "a", [0, 0, 0])]},
         "rig.json: 'joints'[1] ('a'): joint name 'a' is used twice; names must be unique"),
        ({"joints": [_joint("a", None, [0, 0, 0]), _joint("b", "x", [0, 0, 0])]},
         "rig.json: 1 joints name a parent that is not in the file: 'b' -> 'x'"),
        ({"joints": [_joint("a", None, [0, 0, 0]), _joint("b", None, [0, 0, 0])]},
         "rig.json: expected exactly one root joint (parent null), found 2: ['a', 'b']"),
        ({"joints": [_joint("a", "b", [0, 0, 0]), _joint("b", "a", [0, 0, 0])]},
         "rig.json: expected exactly one root joint (parent null), found 0"),
        ({"joints": [_joint("r", None, [0, 0, 0]), _joint("a", "b", [0, 0, 0]), _joint("b", "a", [0, 0, 0])]},
         "rig.json: the parent links of ['a', 'b'] form a cycle (not reachable from root 'r')"),
        ({"joints": [_joint("a", None, [0, 0, 0], end_site=[1, 2])]}, "rig.json: 'joints'[0] ('a'): 'end_site' must be 3 finite numbers"),
        ({"joints": [_joint("a", None, [0, 0, 0], channels="Xrotation")]},
         "rig.json: 'joints'[0] ('a'): 'channels' must be a list of channel names, got 'Xrotation'"),
        ({"units": 1, "joints": [_joint("a", None, [0, 0, 0])]}, "rig.json: 'units' must be a string such as 'm' or 'cm', got 1"),
        ({"joints": [_joint("a", None, [0, 0, 0])], "roles": ["a"]}, "rig.json: 'roles' must map role names to joint names, got list"),
    ],
)
def test_json_errors(tmp_path, data, message):
    path = _write_json(tmp_path, data)
    with pytest.raises(InputError) as err:
        load_rig(path)
    assert str(err.value).startswith(f"{path}: ")
    assert message in str(err.value)


def test_json_reorders_parents_first_and_keeps_order_otherwise(tmp_path):
    data = {
        "units": "cm",
        "joints": [
            _joint("c", "b", [0, 3, 0], tail=[0, 4, 0]),
            _joint("x", "a", [1, 0, 0]),
            _joint("b", "a", [0, 2, 0], tail=[0, 3, 0]),
            _joint("a", None, [0, 1, 0]),
        ],
    }
    rig = load_rig(_write_json(tmp_path, data))
    assert rig.names == ("a", "x", "b", "c")
    np.testing.assert_array_equal(rig.parents, [-1, 0, 0, 2])
    np.testing.assert_allclose(rig.positions, [[0, 1, 0], [1, 0, 0], [0, 2, 0], [0, 3, 0]])
    # a leaf's tail is its end site; a non-leaf tail is its child's head, not an end site
    np.testing.assert_allclose(rig.end_sites[3], [0, 4, 0])
    assert np.isnan(rig.end_sites[[0, 1, 2]]).all()
    assert rig.units == "cm"


def test_json_end_site_wins_over_tail_and_channels_read(tmp_path):
    data = {"joints": [_joint("a", None, [0, 0, 0], tail=[9, 9, 9], end_site=[1, 1, 1], channels=["Xrotation"])]}
    rig = load_rig(_write_json(tmp_path, data))
    np.testing.assert_allclose(rig.end_sites[0], [1, 1, 1])
    assert rig.channels == (("Xrotation",),)


def test_json_round_trip_exact(tmp_path):
    rng = np.random.default_rng(7)
    pos = rng.normal(size=(4, 3)) * np.array([1e-7, 1.0, 1e5])
    ends = np.full((4, 3), np.nan)
    ends[3] = [0.1, 0.2, 0.3]
    chans = (("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"), (), ("Zrotation",), ("Zrotation", "Xrotation", "Yrotation"))
    rig = Rig(names=["h", "s:1", "t 2", "u"], parents=[-1, 0, 1, 1], positions=pos, end_sites=ends, channels=chans, units="mm")
    back = load_rig(save_rig(rig, tmp_path / "r.json"))
    assert back.names == rig.names and back.units == "mm" and back.channels == rig.channels
    np.testing.assert_array_equal(back.positions, rig.positions)  # exact: JSON floats are repr
    np.testing.assert_array_equal(back.end_sites, rig.end_sites)
    np.testing.assert_array_equal(back.parents, rig.parents)


def test_json_written_form(tmp_path):
    rig = read_bvh(data_path("template_rig.bvh"))
    data = rig_to_json(rig.replace(roles=None))
    assert set(data) == {"units", "joints"}
    first = data["joints"][0]
    assert first == {"name": "mixamorig:Hips", "parent": None, "position": list(rig.positions[0])}
    assert "channels" not in first  # default channels are not repeated
    leaves = [j for j in data["joints"] if "end_site" in j]
    assert len(leaves) == int(np.isfinite(rig.end_sites).all(axis=1).sum()) > 0


def test_bvh_json_bvh(tmp_path):
    rig = load_rig(data_path("template_rig.bvh"))
    via = load_rig(save_rig(rig, tmp_path / "t.json"))
    back = load_rig(save_rig(via, tmp_path / "t.bvh"))
    assert back.names == rig.names and back.channels == rig.channels
    np.testing.assert_allclose(back.positions, rig.positions, atol=1e-9, rtol=0)
    np.testing.assert_allclose(back.end_sites, rig.end_sites, atol=1e-9, rtol=0)
    assert back.roles.as_dict() == rig.roles.as_dict()


def test_template_bvh_and_json_agree():
    a, b = load_rig(data_path("template_rig.bvh")), load_rig(data_path("template_rig.json"))
    assert a.names == b.names
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-6)
    assert b.units == "m"


# ---------------------------------------------------------------------------
# the bundled body files


@pytest.mark.parametrize("body", ["dev00_male_avg_T", "dev01_female_avg_T", "dev08_male_avg_A"])
@pytest.mark.parametrize("which", [None, "mixamo", "game_engine", "cmu_mb", "anny"])
def test_body_rigs_load(body, which):
    meta = json.loads(data_path(f"{body}.json").read_text())
    rig = load_rig(data_path(f"{body}.json"), rig=which)
    want = meta["joints"] if which is None else meta["rigs"][which]["joints"]
    assert len(rig) == len(want)
    assert rig.names[0] == want[0]["name"]
    np.testing.assert_allclose(rig.positions[rig.index(want[-1]["name"])], want[-1]["position"])
    assert rig.units == "m" and rig.roles is not None


def test_body_rig_selection_errors(tmp_path):
    path = data_path("dev00_male_avg_T.json")
    with pytest.raises(InputError) as err:
        load_rig(path, rig="unreal")
    assert str(err.value) == f"{path}: no rig 'unreal' in 'rigs'; the file has ['anny', 'cmu_mb', 'game_engine', 'mixamo']"
    plain = _write_json(tmp_path, {"joints": [_joint("a", None, [0, 0, 0])]})
    with pytest.raises(InputError, match="rig='mixamo' given but the file has no 'rigs' table"):
        load_rig(plain, rig="mixamo")
    with pytest.raises(InputError, match="selects a rig inside a JSON body file; a BVH file holds one rig"):
        load_rig(data_path("template_rig.bvh"), rig="mixamo")


# ---------------------------------------------------------------------------
# load_rig / save_rig: files, roles, atomic writes


def test_load_rig_file_errors(tmp_path):
    with pytest.raises(InputError) as err:
        load_rig(tmp_path / "none.bvh")
    assert str(err.value) == f"{tmp_path / 'none.bvh'}: no such file"
    (tmp_path / "r.fbx").write_text("x")
    with pytest.raises(InputError) as err:
        load_rig(tmp_path / "r.fbx")
    assert str(err.value) == f"{tmp_path / 'r.fbx'}: unknown rig format '.fbx'; expected one of .bvh, .json"
    (tmp_path / "d.json").mkdir()
    with pytest.raises(InputError, match="not a file"):
        load_rig(tmp_path / "d.json")


def test_load_rig_roles_none_when_not_found(tmp_path):
    path = _write_json(tmp_path, {"joints": [_joint("a", None, [0, 0, 0]), _joint("b", "a", [0, 1, 0])]})
    assert load_rig(path).roles is None


def test_load_rig_explicit_roles(tmp_path):
    names = ["r", "h", "al", "ar", "fl", "fr"]
    joints = [_joint("r", None, [0, 1, 0])] + [_joint(n, "r", [i, 1, 0]) for i, n in enumerate(names[1:])]
    path = _write_json(tmp_path, {"joints": joints})
    given = dict(zip(["root", "head", "hand_l", "hand_r", "foot_l", "foot_r"], names))
    rig = load_rig(path, roles=given)
    assert {k: rig.names[v] for k, v in rig.roles.as_dict().items()} == given
    # saved roles come back without roles=
    again = load_rig(save_rig(rig, tmp_path / "saved.json"))
    assert again.roles.as_dict() == rig.roles.as_dict()
    # explicit roles that leave some unfound, or name a missing joint, raise
    with pytest.raises(InputError) as err:
        load_rig(path, roles={"root": "r"})
    assert str(err.value).startswith(f"{path}: cannot find the rig roles head, hand_l, hand_r, foot_l, foot_r")
    with pytest.raises(InputError, match=r"rig\.json: roles\['head'\] = 'skull' is not a joint of this rig"):
        load_rig(path, roles={"head": "skull"})


def test_save_rig_errors(tmp_path):
    rig = read_bvh(data_path("template_rig.bvh"))
    with pytest.raises(InputError) as err:
        save_rig(rig, tmp_path / "r.fbx")
    assert str(err.value) == f"{tmp_path / 'r.fbx'}: unknown rig format '.fbx'; expected one of .bvh, .json"
    with pytest.raises(InputError) as err:
        save_rig(rig, tmp_path / "missing" / "r.bvh")
    assert str(err.value) == f"{tmp_path / 'missing' / 'r.bvh'}: the folder {tmp_path / 'missing'} does not exist"
    with pytest.raises(InputError, match="save_rig expects a Rig, got dict"):
        save_rig({"joints": []}, tmp_path / "r.json")


def test_save_rig_is_atomic(tmp_path, monkeypatch):
    rig = read_bvh(data_path("template_rig.bvh"))
    target = tmp_path / "out.bvh"
    target.write_text("old content")

    def broken_replace(src, dst):
        raise OSError("disk full")

    import autorig_warp.io.atomic as atomic_module  # save_rig writes through atomic_path

    monkeypatch.setattr(atomic_module.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        save_rig(rig, target)
    assert target.read_text() == "old content"
    assert sorted(os.listdir(tmp_path)) == ["out.bvh"]  # no temporary file left behind
    monkeypatch.undo()
    save_rig(rig, target)
    assert read_bvh(target).names == rig.names
    assert sorted(os.listdir(tmp_path)) == ["out.bvh"]


def test_subtree_is_the_joint_and_its_descendants_in_rig_order():
    rig = Rig(names=["root", "a", "b", "a1", "b1", "a2"], parents=np.array([-1, 0, 0, 1, 2, 3]),
              positions=np.zeros((6, 3)), units="m")
    assert rig.subtree(1).tolist() == [1, 3, 5]
    assert rig.subtree(2).tolist() == [2, 4]
    assert rig.subtree(0).tolist() == list(range(6))
    assert rig.subtree(5).tolist() == [5]
