"""Tests of autorig_warp.io.roles: errors first, then naming conventions on
small synthetic rigs, then every rig the project ships."""

import pytest

from autorig_warp.data import BODIES, data_path
from autorig_warp.errors import InputError
from autorig_warp.io.bvh import read_bvh
from autorig_warp.io.rig import load_rig
from autorig_warp.io.roles import find_roles, name_words
from autorig_warp.types import CHAINS, ROLE_NAMES, Rig

# A T-pose humanoid: canonical part -> (parent part, position). +X is the left.
BODY = {
    "hips": (None, (0, 1.0, 0)),
    "spine": ("hips", (0, 1.2, 0)),
    "chest": ("spine", (0, 1.4, 0)),
    "neck": ("chest", (0, 1.55, 0)),
    "head": ("neck", (0, 1.65, 0)),
    "shoulder_l": ("chest", (0.1, 1.45, 0)),
    "arm_l": ("shoulder_l", (0.2, 1.45, 0)),
    "forearm_l": ("arm_l", (0.45, 1.45, 0)),
    "hand_l": ("forearm_l", (0.7, 1.45, 0)),
    "finger_l": ("hand_l", (0.8, 1.45, 0)),
    "thigh_l": ("hips", (0.1, 0.95, 0)),
    "shin_l": ("thigh_l", (0.1, 0.5, 0)),
    "foot_l": ("shin_l", (0.1, 0.08, 0)),
    "toe_l": ("foot_l", (0.1, 0.0, 0.12)),
}
BODY.update(
    {
        k.replace("_l", "_r"): (p if p is None else p.replace("_l", "_r"), (-x, y, z))
        for k, (p, (x, y, z)) in list(BODY.items())
        if k.endswith("_l")
    }
)
PARTS = list(BODY)


def humanoid(names: dict, extra=(), above=None) -> Rig:
    """A rig of BODY with each part named by ``names`` (a part left out is left
    out of the rig, its children attached to its parent); ``extra`` adds
    (name, parent name, position) joints; ``above`` = (name, position) puts a
    joint on top, as the hips' parent."""
    rows = [] if above is None else [(above[0], None, above[1])]
    for part in PARTS:
        if part not in names:
            continue
        parent = BODY[part][0]
        while parent is not None and parent not in names:
            parent = BODY[parent][0]
        parent_name = names[parent] if parent else (above[0] if above else None)
        rows.append((names[part], parent_name, BODY[part][1]))
    rows += list(extra)
    index = {r[0]: i for i, r in enumerate(rows)}
    return Rig(
        names=[r[0] for r in rows],
        parents=[index[r[1]] if r[1] is not None else -1 for r in rows],
        positions=[r[2] for r in rows],
    )


def sided(pattern_l, pattern_r, **parts):
    """Names for BODY: ``parts`` maps a sideless part to its base word; sided
    parts go through ``pattern_l`` / ``pattern_r`` (with ``{}``)."""
    out = {}
    for part, word in parts.items():
        if part in ("hips", "spine", "chest", "neck", "head"):
            out[part] = word
        else:
            out[part + "_l"] = pattern_l.format(word)
            out[part + "_r"] = pattern_r.format(word)
    return out


def roles_by_name(rig: Rig, **kw) -> dict:
    r = find_roles(rig, **kw)
    return {k: rig.names[v] for k, v in r.as_dict().items()}


def chain_of(rig: Rig, roles) -> dict:
    return dict(zip(rig.names, roles.chain))


# ---------------------------------------------------------------------------
# errors


def test_not_a_rig():
    with pytest.raises(InputError, match="find_roles expects a Rig, got dict"):
        find_roles({"names": []})


def test_missing_roles_lists_every_one_and_the_hint():
    rig = Rig(names=["Bone", "Bone.001"], parents=[-1, 0], positions=[[0, 0, 0], [0, 1, 0]])
    with pytest.raises(InputError) as err:
        find_roles(rig)
    msg = str(err.value)
    assert msg.startswith("cannot find the rig roles root, head, hand_l, hand_r, foot_l, foot_r in a rig of 2 joints ('Bone', 'Bone.001'): ")
    assert "root: the rig is a single chain" in msg
    assert "hand_l: no left joint named like a wrist or hand and no left arm chain of 3+ joints" in msg
    assert "foot_r: no right joint named like an ankle or foot and no right leg chain of 3+ joints" in msg
    assert msg.endswith(
        "Pass them by name, e.g. roles={'root': '<joint name>', 'head': '<joint name>', 'hand_l': '<joint name>', "
        "'hand_r': '<joint name>', 'foot_l': '<joint name>', 'foot_r': '<joint name>'}"
    )


def test_missing_only_some_roles():
    names = sided("Left{}", "Right{}", hips="Hips", spine="Spine", chest="Chest", shoulder="Shoulder", arm="Arm", forearm="ForeArm", hand="Hand")
    with pytest.raises(InputError) as err:
        find_roles(humanoid(names))
    assert str(err.value).startswith("cannot find the rig roles head, foot_l, foot_r in a rig of ")


@pytest.mark.parametrize(
    "roles, message",
    [
        (["root"], "roles must be a dict {role name: joint name}, got list"),
        ({"pelvis": "Hips"}, "roles has unknown role names ['pelvis']; expected some of ['root', 'head', 'hand_l', 'hand_r', 'foot_l', 'foot_r']"),
        ({"head": "Skull"}, "roles['head'] = 'Skull' is not a joint of this rig (9 joints, e.g. ['Hips', 'Spine', 'Chest', 'Neck', 'Head'])"),
        ({"head": "hand"}, "roles['head'] = 'hand' is not a joint of this rig (similar: ['LeftHand', 'RightHand'])"),
        ({"head": 3}, "roles['head'] = 3 is not a joint of this rig"),
        ({"head": "LeftHand"}, "two roles fall on one joint: {'LeftHand': ['head', 'hand_l']}; pass roles= to name distinct joints"),
    ],
)
def test_explicit_role_errors(roles, message):
    names = sided("Left{}", "Right{}", hips="Hips", spine="Spine", chest="Chest", neck="Neck", head="Head", hand="Hand", foot="Foot")
    with pytest.raises(InputError) as err:
        find_roles(humanoid(names), roles=roles)
    assert str(err.value).startswith(message)


def test_explicit_roles_override_detection():
    rig = read_bvh(data_path("template_rig.bvh"))
    got = roles_by_name(rig, roles={"head": "mixamorig:Neck", "hand_l": "mixamorig:LeftForeArm"})
    assert got["head"] == "mixamorig:Neck" and got["hand_l"] == "mixamorig:LeftForeArm"
    assert got["hand_r"] == "mixamorig:RightHand"
    # the chains follow the roles given: the left hand joint is now below the forearm
    chain = chain_of(rig, find_roles(rig, roles={"hand_l": "mixamorig:LeftForeArm"}))
    assert chain["mixamorig:LeftHand"] == "fingers_l"


# ---------------------------------------------------------------------------
# name splitting


@pytest.mark.parametrize(
    "name, side, words",
    [
        ("mixamorig:LeftHandIndex1", "l", ("hand", "index")),
        ("mixamorig1:RightUpLeg", "r", ("up", "leg")),
        ("mixamorig_LeftArm", "l", ("mixamorig", "arm")),
        ("LHipJoint", "l", ("hip", "joint")),
        ("RThumb", "r", ("thumb",)),
        ("LowerBack", None, ("lower", "back")),
        ("upperarm_l", "l", ("upperarm",)),
        ("upperleg01.L", "l", ("upperleg",)),
        ("toe1-1.R", "r", ("toe",)),
        ("f_index.01.L", "l", ("f", "index")),
        ("Skeleton_arm_joint_L__4_", "l", ("skeleton", "arm", "joint")),
        ("Bip01 R UpperArm", "r", ("bip", "upper", "arm")),
        ("leg-left", "l", ("leg",)),
        ("lhand", "l", ("hand",)),
        ("righthand", "r", ("hand",)),
        ("ring_01_l", "l", ("ring",)),
        ("spine.006", None, ("spine",)),
        ("HeadTop_End", None, ("head", "top", "end")),
        ("eye_L_R", None, ("eye",)),
    ],
)
def test_name_words(name, side, words):
    assert name_words(name) == (side, words)


# ---------------------------------------------------------------------------
# conventions on synthetic rigs

CONVENTIONS = {
    "mixamo": sided("mixamorig:Left{}", "mixamorig:Right{}", hips="mixamorig:Hips", spine="mixamorig:Spine",
                    chest="mixamorig:Spine1", neck="mixamorig:Neck", head="mixamorig:Head", shoulder="Shoulder",
                    arm="Arm", forearm="ForeArm", hand="Hand", finger="HandIndex1", thigh="UpLeg", shin="Leg",
                    foot="Foot", toe="ToeBase"),
    "mixamo_underscore": sided("mixamorig_Left{}", "mixamorig_Right{}", hips="mixamorig_Hips", spine="mixamorig_Spine",
                               chest="mixamorig_Spine1", neck="mixamorig_Neck", head="mixamorig_Head", arm="Arm",
                               forearm="ForeArm", hand="Hand", thigh="UpLeg", shin="Leg", foot="Foot"),
    "unreal": sided("{}_l", "{}_r", hips="pelvis", spine="spine_01", chest="spine_02", neck="neck_01", head="head",
                    shoulder="clavicle", arm="upperarm", forearm="lowerarm", hand="hand", finger="index_01",
                    thigh="thigh", shin="calf", foot="foot", toe="ball"),
    "blender": sided("{}.L", "{}.R", hips="hips", spine="spine", chest="chest", neck="neck", head="head",
                     shoulder="shoulder", arm="upper_arm", forearm="forearm", hand="hand", finger="f_index.01",
                     thigh="thigh", shin="shin", foot="foot", toe="toe"),
    "makehuman": sided("{}.L", "{}.R", hips="root", spine="spine03", chest="spine01", neck="neck01", head="head",
                       shoulder="clavicle", arm="upperarm01", forearm="lowerarm01", hand="wrist",
                       finger="finger2-1", thigh="upperleg01", shin="lowerleg01", foot="foot", toe="toe1-1"),
    "bip01": sided("Bip01 L {}", "Bip01 R {}", hips="Bip01 Pelvis", spine="Bip01 Spine", chest="Bip01 Spine1",
                   neck="Bip01 Neck", head="Bip01 Head", shoulder="Clavicle", arm="UpperArm", forearm="Forearm",
                   hand="Hand", finger="Finger0", thigh="Thigh", shin="Calf", foot="Foot", toe="Toe0"),
    "prefix_lr": sided("L{}", "R{}", hips="Hips", spine="Spine", chest="Chest", neck="Neck", head="Head",
                       arm="Arm", forearm="ForeArm", hand="Hand", thigh="Thigh", shin="Shin", foot="Foot"),
    "lowercase_glued": sided("l{}", "r{}", hips="hip", spine="abdomen", chest="chest", neck="neck", head="head",
                             shoulder="collar", arm="shldr", forearm="forearm", hand="hand", thigh="thigh",
                             shin="shin", foot="foot"),
}


@pytest.mark.parametrize("convention", list(CONVENTIONS))
def test_conventions(convention):
    names = CONVENTIONS[convention]
    rig = humanoid(names)
    got = roles_by_name(rig)
    assert got == {
        "root": names["hips"],
        "head": names["head"],
        "hand_l": names["hand_l"],
        "hand_r": names["hand_r"],
        "foot_l": names["foot_l"],
        "foot_r": names["foot_r"],
    }
    chain = chain_of(rig, find_roles(rig))
    for part, want in [("hips", "spine"), ("chest", "spine"), ("neck", "head"), ("head", "head"), ("shoulder_l", "arm_l"),
                       ("arm_r", "arm_r"),
                       ("forearm_l", "arm_l"), ("hand_r", "arm_r"), ("finger_l", "fingers_l"),
                       ("thigh_r", "leg_r"), ("toe_l", "leg_l"), ("foot_r", "leg_r")]:  # fmt: skip
        if part in names:
            assert chain[names[part]] == want, f"{convention}: {names[part]} is {chain[names[part]]}, want {want}"


def test_floor_root_is_skipped_and_labelled_other():
    # game-engine style: 'root' on the floor between the feet, pelvis below it
    rig = humanoid(CONVENTIONS["unreal"], above=("root", (0, 0, 0)))
    r = find_roles(rig)
    assert rig.names[r.root] == "pelvis"
    assert r.chain[rig.index("root")] == "other"


def test_root_without_hips_name_is_the_first_branch():
    names = sided("{}_L", "{}_R", hips="torso_1", spine="torso_2", chest="torso_3", neck="neck", head="head",
                  arm="arm", forearm="forearm", hand="hand", thigh="thigh", shin="shin", foot="foot")  # fmt: skip
    rig = humanoid(names, above=("Armature", (0, 0, 0)))
    assert rig.names[0] == "Armature"
    assert roles_by_name(rig)["root"] == "torso_1"


def test_unnamed_limbs_use_the_hierarchy():
    # glTF-sample style (CesiumMan): limbs named only by number. The hand is the
    # last joint of the arm chain, the foot the third of the leg chain (thigh,
    # knee, ankle, toe), the head the deepest neck joint
    names = {"hips": "torso_joint_1", "spine": "torso_joint_2", "chest": "torso_joint_3",
             "neck": "neck_joint_1", "head": "neck_joint_2"}  # fmt: skip
    for side in "lr":
        for part, joint in [("arm", "arm_joint_{}_1"), ("forearm", "arm_joint_{}_2"), ("hand", "arm_joint_{}_3"),
                            ("thigh", "leg_joint_{}_1"), ("shin", "leg_joint_{}_2"), ("foot", "leg_joint_{}_3"),
                            ("toe", "leg_joint_{}_5")]:  # fmt: skip
            names[f"{part}_{side}"] = joint.format(side.upper())
    rig = humanoid(names)
    got = roles_by_name(rig)
    assert got == {"root": "torso_joint_1", "head": "neck_joint_2", "hand_l": "arm_joint_L_3", "hand_r": "arm_joint_R_3",
                   "foot_l": "leg_joint_L_3", "foot_r": "leg_joint_R_3"}  # fmt: skip


def test_short_unnamed_limbs_are_not_guessed():
    # an arm of two joints has no hand to find: say so rather than guess
    rig = humanoid({"hips": "hips", "head": "head", "arm_l": "arm_L_1", "forearm_l": "arm_L_2", "foot_l": "foot_L",
                    "arm_r": "arm_R_1", "forearm_r": "arm_R_2", "foot_r": "foot_R"})  # fmt: skip
    with pytest.raises(InputError, match=r"cannot find the rig roles hand_l, hand_r in a rig of 8 joints"):
        find_roles(rig)


def test_rigify_spine_numbers_give_the_head():
    names = sided("{}.L", "{}.R", hips="spine", spine="spine.001", chest="spine.003", neck="spine.004",
                  head="spine.006", arm="upper_arm", forearm="forearm", hand="hand", thigh="thigh", shin="shin",
                  foot="foot", toe="toe")  # fmt: skip
    rig = humanoid(names, extra=[("face", "spine.006", (0, 1.7, 0.1)), ("nose", "face", (0, 1.7, 0.15)), ("jaw", "face", (0, 1.6, 0.1))])
    r = find_roles(rig)
    assert rig.names[r.head] == "spine.006" and rig.names[r.root] == "spine"
    chain = chain_of(rig, r)
    assert chain["spine.004"] == "head" and chain["nose"] == "head" and chain["spine.003"] == "spine"


def test_helpers_and_end_bones_are_not_roles():
    names = dict(CONVENTIONS["unreal"])
    extra = [
        ("ik_hand_root", "pelvis", (0, 0, 0)),
        ("ik_hand_l", "ik_hand_root", (0.7, 1.45, 0)),
        ("ik_foot_l", "ik_hand_root", (0.1, 0.08, 0)),
        ("head_end", "head", (0, 1.8, 0)),
        ("upperarm_twist_01_l", "upperarm_l", (0.3, 1.45, 0)),
    ]
    rig = humanoid(names, extra=extra)
    r = find_roles(rig)
    assert {k: rig.names[v] for k, v in r.as_dict().items()}["hand_l"] == "hand_l"
    assert rig.names[r.foot_l] == "foot_l" and rig.names[r.head] == "head"
    chain = chain_of(rig, r)
    assert chain["ik_hand_l"] == "other" and chain["ik_hand_root"] == "other"
    assert chain["head_end"] == "head" and chain["upperarm_twist_01_l"] == "arm_l"


def test_wrist_beats_hand():
    # KayKit style: wrist.l -> hand.l; the role is the wrist
    names = sided("{}.l", "{}.r", hips="hips", spine="spine", chest="chest", head="head", arm="upperarm",
                  forearm="lowerarm", hand="wrist", finger="hand", thigh="upperleg", shin="lowerleg", foot="foot")  # fmt: skip
    rig = humanoid(names)
    r = find_roles(rig)
    assert rig.names[r.hand_l] == "wrist.l"
    assert r.chain[rig.index("hand.l")] == "fingers_l"


def test_chain_labels_are_all_known():
    rig = humanoid(CONVENTIONS["mixamo"], extra=[("Prop", "mixamorig:Hips", (0, 1, 0.3))])
    r = find_roles(rig)
    assert set(r.chain) <= set(CHAINS) and len(r.chain) == len(rig)
    assert r.chain[rig.index("Prop")] == "other"


# ---------------------------------------------------------------------------
# every rig the project ships

RIGS = [("template_rig.bvh", None)] + [(f"{b}.json", k) for b in BODIES for k in (None, "mixamo", "game_engine", "cmu_mb", "anny")]

EXPECTED = {
    None: ("mixamorig:Hips", "mixamorig:Head", "mixamorig:LeftHand", "mixamorig:RightHand", "mixamorig:LeftFoot", "mixamorig:RightFoot"),
    "mixamo": ("mixamorig:Hips", "mixamorig:Head", "mixamorig:LeftHand", "mixamorig:RightHand", "mixamorig:LeftFoot", "mixamorig:RightFoot"),
    "game_engine": ("pelvis", "head", "hand_l", "hand_r", "foot_l", "foot_r"),
    "cmu_mb": ("Hips", "Head", "LeftHand", "RightHand", "LeftFoot", "RightFoot"),
    "anny": ("root", "head", "wrist.L", "wrist.R", "foot.L", "foot.R"),
}

KNOWN_CHAINS = {
    None: {"mixamorig:Spine1": "spine", "mixamorig:Neck": "head", "mixamorig:LeftShoulder": "arm_l", "mixamorig:RightForeArm": "arm_r",
           "mixamorig:LeftHandThumb2": "fingers_l", "mixamorig:RightUpLeg": "leg_r", "mixamorig:LeftToeBase": "leg_l"},
    "game_engine": {"Root": "other", "spine_03": "spine", "neck_01": "head", "clavicle_l": "arm_l", "pinky_02_r": "fingers_r",
                    "thigh_l": "leg_l", "ball_r": "leg_r"},
    "cmu_mb": {"LowerBack": "spine", "Neck1": "head", "LThumb": "fingers_l", "RightFingerBase": "fingers_r", "LHipJoint": "leg_l",
               "RightToeBase": "leg_r", "LeftShoulder": "arm_l"},
    "anny": {"spine05": "spine", "neck03": "head", "eye.L": "head", "clavicle.R": "arm_r", "metacarpal2.L": "fingers_l",
             "finger5-3.R": "fingers_r", "pelvis.L": "leg_l", "toe5-3.R": "leg_r", "upperleg02.L": "leg_l"},
}  # fmt: skip
KNOWN_CHAINS["mixamo"] = KNOWN_CHAINS[None]


@pytest.mark.parametrize("file, which", RIGS, ids=[f"{f}:{k}" for f, k in RIGS])
def test_bundled_rigs(file, which):
    rig = load_rig(data_path(file), rig=which)
    r = rig.roles
    assert r is not None
    assert tuple(rig.names[getattr(r, n)] for n in ROLE_NAMES) == EXPECTED[which]
    pos = rig.positions
    root = pos[r.root]
    # +X is the character's left; hands out to the sides, head above, feet below
    assert pos[r.hand_l, 0] > root[0] + 0.3 and pos[r.hand_r, 0] < root[0] - 0.3
    assert pos[r.foot_l, 0] > root[0] and pos[r.foot_r, 0] < root[0]
    assert pos[r.head, 1] > root[1] + 0.4 > pos[r.foot_l, 1] + 0.4
    for name, want in KNOWN_CHAINS[which].items():
        assert r.chain[rig.index(name)] == want, f"{name}: {r.chain[rig.index(name)]}, want {want}"
    # every joint below a hand is a finger of that side; every joint of a side's chain is on that side
    for i in range(len(rig)):
        if r.hand_l in _ancestors(rig, i):
            assert r.chain[i] == "fingers_l"
        if r.chain[i].endswith("_l"):
            assert pos[i, 0] > root[0] - 1e-6, rig.names[i]
        if r.chain[i].endswith("_r"):
            assert pos[i, 0] < root[0] + 1e-6, rig.names[i]
    # recomputing on the rig gives the same answer (load_rig attaches find_roles' result)
    assert find_roles(rig).chain == r.chain


def _ancestors(rig, i):
    out = []
    while rig.parents[i] >= 0:
        i = int(rig.parents[i])
        out.append(i)
    return out
