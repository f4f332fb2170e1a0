"""Chains by role (chains.py), path geometry (paths.py) and the placement
(place.py) on stick figures, for every rig convention and for rigs with roll
joints, long spines and no end sites."""

import json

import numpy as np
import pytest

import autorig_warp as ar
from autorig_warp import FitError
from autorig_warp.chains import find_chains, template_points
from autorig_warp.data import data_path
from autorig_warp.evaluate import evaluate, recorded_height
from autorig_warp.io.rig import load_rig, rig_from_json, rig_to_json
from autorig_warp.io.roles import find_roles
from autorig_warp.paths import arc, at_fraction, extend_tip, march_out, narrowest, outward
from autorig_warp.pipeline import default_template
from autorig_warp.place import place_joints
from autorig_warp.tree import correspond_tree

from test_correspond_fit import graph_of, stick_figure

TEMPLATE_JSON = data_path("template_rig.json")
RIGS = ("mixamo", "game_engine", "cmu_mb", "anny")


def rig_named(name):
    return load_rig(TEMPLATE_JSON, rig=name)


def edited(rig, edit):
    """The rig after ``edit(joints)`` on its JSON joint list, roles found again."""
    doc = rig_to_json(rig)
    doc.pop("roles", None)
    edit(doc["joints"])
    out = rig_from_json(doc)
    return out.replace(roles=find_roles(out), units=rig.units)


def insert(joints, child, name, t=0.5):
    """A joint ``name`` on the bone into ``child``, at fraction ``t`` of it."""
    by = {j["name"]: j for j in joints}
    c = by[child]
    p = by[c["parent"]]
    pos = (1 - t) * np.array(p["position"]) + t * np.array(c["position"])
    joints.append({"name": name, "parent": p["name"], "position": pos.tolist()})
    c["parent"] = name


def names(rig, joints):
    return [rig.names[j] for j in joints]


# --- chains by role --------------------------------------------------------------------


@pytest.mark.parametrize("convention, upper, middle, spine, neck, above", [
    ("mixamo", "mixamorig:LeftArm", "mixamorig:LeftForeArm", 3, 1, []),
    ("game_engine", "upperarm_l", "lowerarm_l", 3, 1, ["Root"]),
    ("cmu_mb", "LeftArm", "LeftForeArm", 3, 2, []),
    ("anny", "upperarm01.L", "lowerarm01.L", 5, 3, []),
])
def test_every_convention_resolves_its_arms_spine_and_neck(convention, upper, middle, spine, neck, above):
    rig = rig_named(convention)
    c = find_chains(rig)
    assert rig.names[c.arm_l.upper] == upper and rig.names[c.arm_l.middle] == middle
    assert rig.names[c.arm_l.end] == rig.names[rig.roles.hand_l]
    assert len(c.spine) == spine and len(c.neck) == neck and names(rig, c.above) == above
    # the left arm is on +X, the right on -X
    assert rig.positions[c.arm_l.upper, 0] > 0 > rig.positions[c.arm_r.upper, 0]
    # every joint is in exactly one place of the record
    placed = [c.root, *c.above, *c.spine, *c.neck, c.head, *c.rest]
    for limb in c.limbs.values():
        placed += [*limb.base, limb.upper, limb.middle, limb.end, *limb.between, *limb.digits]
    assert sorted(placed) == list(range(len(rig)))


def test_makehuman_twist_segments_are_between_not_roles():
    rig = rig_named("anny")
    c = find_chains(rig)
    assert names(rig, c.arm_l.between) == ["upperarm02.L", "lowerarm02.L"]
    assert names(rig, c.leg_l.between) == ["upperleg02.L", "lowerleg02.L"]
    assert names(rig, c.arm_l.base) == ["clavicle.L", "shoulder01.L"]
    assert names(rig, c.leg_l.base) == ["pelvis.L"]


def test_roll_joints_do_not_shift_the_roles():
    # the review's case: a roll joint in each forearm; chain[-3] took it for the upper arm
    def rolls(joints):
        for side in ("Left", "Right"):
            insert(joints, f"mixamorig:{side}Hand", f"{side}ForeArmRoll")
            insert(joints, f"mixamorig:{side}ForeArm", f"{side}UpperArmRoll")
    rig = edited(default_template(), rolls)
    c = find_chains(rig)
    assert rig.names[c.arm_l.upper] == "mixamorig:LeftArm" and rig.names[c.arm_l.middle] == "mixamorig:LeftForeArm"
    assert names(rig, c.arm_l.between) == ["LeftUpperArmRoll", "LeftForeArmRoll"]


def test_an_arm_of_unnamed_joints_takes_the_two_before_the_hand():
    rig = rig_named("mixamo")
    odd = {n: f"j{i}" for i, n in enumerate(rig.names) if "Arm" in n}
    renamed = rig.replace(names=[odd.get(n, n) for n in rig.names], roles=None)
    c = find_chains(renamed.replace(roles=find_roles(renamed)))
    assert renamed.names[c.arm_l.upper] == odd["mixamorig:LeftArm"]
    assert renamed.names[c.arm_l.middle] == odd["mixamorig:LeftForeArm"]


def test_a_limb_too_short_to_resolve_is_refused_naming_it():
    def short(joints):
        by = {j["name"]: j for j in joints}
        by["mixamorig:LeftHand"]["parent"] = "mixamorig:Spine2"
        for name in ("mixamorig:LeftShoulder", "mixamorig:LeftArm", "mixamorig:LeftForeArm"):
            joints.remove(by[name])
    rig = edited(rig_named("mixamo"), short)
    with pytest.raises(FitError, match="the arm l chain cannot be resolved.*'mixamorig:Spine2'.*'mixamorig:LeftHand'"):
        find_chains(rig)


def test_leaf_joints_without_end_sites_get_one():
    rig = rig_named("mixamo")
    bare = rig.replace(end_sites=np.full((len(rig), 3), np.nan))
    pts = template_points(bare)
    n = len(rig)
    head, toe = rig.index("mixamorig:Head"), rig.index("mixamorig:LeftToeBase")
    tip = rig.index("mixamorig:LeftHandMiddle3")
    # the crown from the shoulders' and hips' heights: within 1 % of the template's height of the real one
    assert abs(pts[head + n, 1] - rig.end_sites[head, 1]) < 0.01 * 1.7
    # the toe ends forward of the ball, above the floor; the finger carries on its line
    assert pts[toe + n, 2] > rig.positions[toe, 2] and pts[toe + n, 1] > 0
    d1 = pts[tip + n] - rig.positions[tip]
    d0 = rig.positions[tip] - rig.positions[rig.parents[tip]]
    assert np.allclose(d1, d0)
    inner = rig.index("mixamorig:LeftHand")  # not a leaf: no end site made
    assert np.isnan(pts[inner + n]).all()


def test_a_toe_end_site_short_of_the_toes_is_moved_out():
    from autorig_warp.chains import TOE_RATIO, TOE_SHORT

    cmu, mixamo = rig_named("cmu_mb"), rig_named("mixamo")
    for rig, short in ((cmu, True), (mixamo, False)):
        n, pts = len(rig), template_points(rig)
        for side in ("Left", "Right"):
            prefix = "mixamorig:" if rig is mixamo else ""
            toe, foot = rig.index(f"{prefix}{side}ToeBase"), rig.index(f"{prefix}{side}Foot")
            bone = np.linalg.norm(rig.positions[toe] - rig.positions[foot])
            given = rig.end_sites[toe] - rig.positions[toe]
            made = pts[toe + n] - rig.positions[toe]
            assert (np.linalg.norm(given) < TOE_SHORT * bone) == short
            if short:  # along its own direction, TOE_RATIO times the foot bone
                assert np.linalg.norm(made) == pytest.approx(TOE_RATIO * bone)
                assert np.allclose(np.cross(made, given), 0, atol=1e-12) and made @ given > 0
            else:
                assert np.allclose(made, given)
    # the rig's own end sites are not changed
    assert np.isfinite(cmu.end_sites[cmu.index("LeftToeBase")]).all()
    assert np.linalg.norm(cmu.end_sites[cmu.index("LeftToeBase")] - cmu.positions[cmu.index("LeftToeBase")]) < 0.03


# --- path geometry ---------------------------------------------------------------------


def test_a_march_from_a_voxel_centre_leaves_the_solid_at_its_face():
    solid = np.zeros((10, 3, 3), bool)
    solid[:7, 1, 1] = True
    end = march_out(np.array([2.5, 1.5, 1.5]), np.array([1.0, 0, 0]), solid)
    assert 6.5 <= end[0] < 7.0 and np.allclose(end[1:], 1.5)
    assert np.allclose(march_out(np.array([2.5, 1.5, 1.5]), np.zeros(3), solid), [2.5, 1.5, 1.5])


def test_arc_fractions_and_outward():
    line = np.array([[0, 0, 0], [3, 0, 0], [3, 4, 0]], float)
    assert np.allclose(arc(line), [0, 3, 7])
    assert np.allclose(at_fraction(line, [0, 3 / 7, 1, 2]), [[0, 0, 0], [3, 0, 0], [3, 4, 0], [3, 4, 0]])
    back = np.array([[0, 0, 0], [2, 0, 0], [1, 0, 0], [3, 0, 0]], float)
    assert np.allclose(outward(back), [[0, 0, 0], [2, 0, 0], [3, 0, 0]])


def test_the_stick_figures_arm_tip_is_where_its_solid_ends():
    m, grid = stick_figure()
    g = graph_of(m)
    marks = correspond_tree(g, grid)
    pts = g.points[[marks.index["chest"], marks.index["hand_l"]]] + 0.5
    line = np.linspace(pts[0], pts[1], 40)
    tip = extend_tip(line, grid.solid, grid.shape[1] - 2)
    # the drawing is dilated by 2 voxels: the solid ends 2 voxels past the line's end
    assert 101.5 <= tip[0] < 103.0


def test_narrowest_finds_a_waist():
    solid = np.zeros((20, 40, 20), bool)
    yy = np.arange(40)
    for y in yy:
        r = 3 if 18 <= y <= 21 else 7
        solid[10 - r:10 + r, y, 10 - r:10 + r] = True
    path = np.column_stack([np.full(40, 10.0), yy + 0.5, np.full(40, 10.0)])
    k = narrowest(path, solid, (0.15, 0.85))
    assert 17 <= path[k, 1] <= 22  # the waist is y 18-21; a voxel below is as close to its edge


# --- placement on a stick figure, any convention ---------------------------------------


@pytest.fixture(scope="module")
def stick():
    m, grid = stick_figure()
    g = graph_of(m)
    return g, grid, correspond_tree(g, grid)


@pytest.mark.parametrize("convention", RIGS)
def test_stick_figure_placement_keeps_every_chain_in_order(stick, convention):
    g, grid, marks = stick
    rig = rig_named(convention)
    c = find_chains(rig)
    fitted = place_joints(rig, g, grid, marks)
    p = fitted.positions
    height = (grid.shape[1] - 2) * grid.pitch
    # shoulder ball, elbow, wrist out along the arm (+X on the left), in that order
    x = p[[c.arm_l.upper, c.arm_l.middle, c.arm_l.end], 0]
    assert np.all(np.diff(x) > 0), x
    # the spine climbs from the pelvis to the head; the knees are between hips and ankles
    torso = p[[c.root, *c.spine, *c.neck, c.head], 1]
    assert np.all(np.diff(torso) >= -0.01 * height), torso
    for leg in (c.leg_l, c.leg_r):
        assert p[leg.upper, 1] > p[leg.middle, 1] > p[leg.end, 1]
    # the root stands at the pelvis junction's height, a floor Root below it
    assert abs(p[c.root, 1] - marks.pelvis[1]) < 0.06 * height
    for j in c.above:
        assert p[j, 1] < p[c.root, 1] - 0.3 * height


# --- the dev body with the rigs that used to break -------------------------------------


@pytest.fixture(scope="module")
def dev00():
    mesh = ar.load_mesh(data_path("dev00_male_avg_T.ply"))
    path = data_path("dev00_male_avg_T.json")
    return mesh, load_rig(path), recorded_height(path), path


def test_roll_joints_in_the_arms_leave_the_hands_where_they_were(dev00):
    # the review: one roll joint per forearm moved dev00's LeftHand from 0.44 % to 6.9 %
    mesh, truth, height, _ = dev00
    plain = default_template()

    def rolls(joints):
        for side in ("Left", "Right"):
            insert(joints, f"mixamorig:{side}Hand", f"{side}ForeArmRoll", 0.4)
            insert(joints, f"mixamorig:{side}ForeArm", f"{side}UpperArmRoll", 0.6)
    rolled = edited(plain, rolls)
    a = evaluate(ar.fit_rig(mesh, plain, resolution=100).rig, truth, height=height)
    b = evaluate(ar.fit_rig(mesh, rolled, resolution=100).rig, truth, height=height)
    for joint in ("LeftHand", "RightHand", "LeftForeArm", "RightForeArm", "LeftArm", "RightArm"):
        assert b.by_joint()[joint] < a.by_joint()[joint] + 0.2, joint


def test_twist_joints_keep_their_fraction_of_the_bone(dev00):
    mesh = dev00[0]
    rig = rig_named("anny")
    fitted = ar.fit_rig(mesh, rig, resolution=100).rig
    for side in ("L", "R"):
        for a, m, b in (("upperarm01", "upperarm02", "lowerarm01"), ("lowerarm01", "lowerarm02", "wrist"),
                        ("upperleg01", "upperleg02", "lowerleg01"), ("lowerleg01", "lowerleg02", "foot")):
            a, m, b = (rig.index(f"{n}.{side}") for n in (a, m, b))
            t, p = rig.positions, fitted.positions
            f_t = np.linalg.norm(t[m] - t[a]) / np.linalg.norm(t[b] - t[a])
            f_f = np.linalg.norm(p[m] - p[a]) / np.linalg.norm(p[b] - p[a])
            # on the bone (a voxel of slack for the joints moved inside the solid)
            off = np.linalg.norm(np.cross(p[m] - p[a], p[b] - p[a])) / np.linalg.norm(p[b] - p[a])
            assert abs(f_f - f_t) < 0.03 and off < 0.01 * mesh.height, (rig.names[m], f_t, f_f, off)


def test_a_four_joint_spine_fits(dev00):
    mesh, truth, height, _ = dev00
    rig = edited(default_template(), lambda js: insert(js, "mixamorig:Spine2", "Spine1b"))
    assert len(find_chains(rig).spine) == 4
    err = evaluate(ar.fit_rig(mesh, rig, resolution=100).rig, truth, height=height)
    assert err.core_mean < 2.0 and err.max < 5.0


@pytest.mark.parametrize("convention", ["game_engine", "cmu_mb", "anny"])
def test_each_convention_fits_the_dev_body(dev00, convention):
    mesh, _, height, path = dev00
    truth = load_rig(path, rig=convention)
    rig = rig_named(convention)
    err = evaluate(ar.fit_rig(mesh, rig, resolution=100).rig, truth, height=height)
    core = find_chains(rig).core
    worst = max(err.percent[list(err.names).index(rig.names[j])] for j in core)
    # measured at R=100: means 1.4-1.9 %, core joints under 4 %
    assert err.mean < 2.5 and worst < 5.0, (err.mean, worst)


def test_a_json_rig_without_tails_fits(dev00, tmp_path):
    mesh, truth, height, _ = dev00
    doc = json.loads(TEMPLATE_JSON.read_text())
    for joint in doc["joints"]:
        joint.pop("tail", None)
    path = tmp_path / "bare.json"
    path.write_text(json.dumps({"units": "m", "joints": doc["joints"]}))
    bare = load_rig(path)
    assert np.isnan(bare.end_sites).all()
    result = ar.fit_rig(mesh, bare, resolution=100)
    err = evaluate(result.rig, truth, height=height)
    with_tails = evaluate(ar.fit_rig(mesh, rig_named("mixamo"), resolution=100).rig, truth, height=height)
    assert err.mean < with_tails.mean + 0.3
    # the leaves got end sites, the head's at the top of the head
    head = result.rig.index("mixamorig:Head")
    assert np.isfinite(result.rig.end_sites[head]).all()
    assert result.rig.end_sites[head, 1] > mesh.bounds[1, 1] - 0.03 * height


def test_feet_outside_the_root_are_refused_naming_the_leg():
    # an IK-style rig: the feet hang from a floor joint beside the hips, not below them
    def ik_feet(joints):
        joints.insert(0, {"name": "Floor", "parent": None, "position": [0.0, 0.0, 0.0]})
        by = {j["name"]: j for j in joints}
        by["mixamorig:Hips"]["parent"] = "Floor"
        by["mixamorig:LeftFoot"]["parent"] = "Floor"
    rig = edited(rig_named("mixamo"), ik_feet)
    with pytest.raises(FitError, match=r"the leg l chain cannot be resolved: 'mixamorig:LeftFoot' does not descend"):
        find_chains(rig)


def test_a_bent_limb_path_shows_its_articulation_and_a_straight_one_does_not():
    # issue 15: joints from the shape where it speaks (a knee bent 90 deg), the prior where it is silent
    from autorig_warp.paths import arc
    from autorig_warp.anatomy import ART_BEND_DEG, bend as _bend

    down = np.column_stack([np.zeros(41), -np.arange(41.0), np.zeros(41)])
    forward = np.column_stack([np.zeros(60), np.full(60, -40.0), np.arange(1.0, 61)])
    bent = np.vstack([down, forward])  # a thigh down, then a shin forward: bends 90 deg at index 40
    s = arc(bent)
    window = np.flatnonzero(np.abs(s / s[-1] - 0.4) <= 0.12)
    assert _bend(bent, s, window) == 40
    straight = np.column_stack([np.zeros(101), -np.arange(101.0), np.zeros(101)])
    s = arc(straight)
    assert _bend(straight, s, np.flatnonzero(np.abs(s / s[-1] - 0.4) <= 0.12)) is None
    # a slight bend (a straight human leg's skeleton: up to 18 deg) stays with the prior
    tilt = np.radians(ART_BEND_DEG / 2)
    slight = np.vstack([down, down[-1] + np.outer(np.arange(1.0, 61), [0, -np.cos(tilt), np.sin(tilt)])])
    s = arc(slight)
    assert _bend(slight, s, np.flatnonzero(np.abs(s / s[-1] - 0.4) <= 0.12)) is None
