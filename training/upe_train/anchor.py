"""The 52-joint anchor skeleton (SMPL-H layout) and the deterministic mapping of
each source convention's body joints onto it.

Why: every skeleton is compared in one space. The anchor's names and parents are
the SMPL-H ones (shared/data/SMPLH_SKELETON_FACTS.md), its body rest offsets the
neutral SMPL T-pose, its finger rest offsets designed here (see FINGER_REST).

Correspondence (``body_weights``): each of the 22 anchor body joints is an affine
combination (weights sum to 1) of source joints, fixed per skeleton and computed
once from its rest offsets, so ``anchor_body = W @ source_positions`` per frame:
* pelvis, hips, knees, ankles, feet (ball of foot / toe base), shoulders, elbows,
  wrists, neck (base of neck), head: one source joint each (tables below).
* spine1/2/3: the points at the SMPL arc-length fractions (pelvis->spine1->
  spine2->spine3->neck: 0.2405, 0.4999, 0.6036) of the source's rest polyline from
  its root to its neck joint (interpolation weights between two source joints).
* collars: 40% of the way from the source clavicle joint to its upper-arm joint
  (source clavicles sit on the midline in CMU files, SMPL's are lateral).
The 30 finger joints come from the procedural hand model (upe_train.handmodel).

Subject offsets (``subject_offsets``): anchor bone j's rest offset for a subject is
its bone length (median over frames of |p_j - p_parent|) times the unit direction
of the SMPL/anchor rest offset, so offsets carry proportions, never a rest pose.
"""

from __future__ import annotations

from typing import Dict, List, Optional

import numpy as np

NAMES = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle", "right_ankle",
    "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_index1", "left_index2", "left_index3", "left_middle1", "left_middle2", "left_middle3",
    "left_pinky1", "left_pinky2", "left_pinky3", "left_ring1", "left_ring2", "left_ring3",
    "left_thumb1", "left_thumb2", "left_thumb3",
    "right_index1", "right_index2", "right_index3", "right_middle1", "right_middle2", "right_middle3",
    "right_pinky1", "right_pinky2", "right_pinky3", "right_ring1", "right_ring2", "right_ring3",
    "right_thumb1", "right_thumb2", "right_thumb3",
]
PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 22, 23, 20, 25, 26, 20,
           28, 29, 20, 31, 32, 20, 34, 35, 21, 37, 38, 21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50]
J = 52
BODY = 22
IDX = {n: i for i, n in enumerate(NAMES)}

# Neutral SMPL rest offsets (child - parent, metres, Y-up, +Z forward, +X left), joints 0-21.
SMPL_BODY_OFFSETS = np.array([
    [0.0, 0.0, 0.0], [0.05858135, -0.08228004, -0.01766408], [-0.06030973, -0.09051332, -0.01354254],
    [0.00443945, 0.12440352, -0.03838522], [0.04345142, -0.38646945, 0.008037],
    [-0.04325663, -0.38368791, -0.00484304], [0.00448844, 0.1379564, 0.02682033],
    [-0.01479032, -0.42687458, -0.037428], [0.01905555, -0.4200455, -0.03456167],
    [-0.00226458, 0.05603239, 0.00285505], [0.04105436, -0.06028581, 0.12204243],
    [-0.03483987, -0.06210566, 0.13032329], [-0.0133902, 0.21163553, -0.03346758],
    [0.07170245, 0.11399969, -0.01889817], [-0.08295366, 0.11247234, -0.02370739],
    [0.01011321, 0.08893734, 0.05040987], [0.12292141, 0.04520509, -0.019046],
    [-0.11322832, 0.04685326, -0.00847207], [0.2553319, -0.01564902, -0.02294649],
    [-0.26012748, -0.01436928, -0.03126873], [0.26570925, 0.01269811, -0.00737473],
    [-0.26910836, 0.00679372, -0.00602676],
])
SMPL_FOREARM = float(np.linalg.norm(SMPL_BODY_OFFSETS[20]))  # elbow -> wrist, scales the hand

# Finger rest positions designed for upe (no public SMPL-H finger table exists):
# left hand, relative to the wrist, in hand coordinates (a = along the hand to the
# knuckles, t = toward the thumb, n = out of the palm), metres, for an adult hand
# of ~19 cm (wrist to middle fingertip) with the palm flat. MCP knuckles on a
# slight arc; phalanx lengths from anthropometric averages (proximal, middle).
# The anchor T-pose has palms down, thumbs forward: left a=+X, t=+Z, n=-Y;
# right a=-X, t=+Z, n=-Y (the mirror image).
FINGERS = ["index", "middle", "pinky", "ring"]  # SMPL-H order of the chains after the wrist
KNUCKLE = {"index": (0.086, 0.026, 0.0), "middle": (0.090, 0.006, 0.0), "ring": (0.085, -0.013, 0.0),
           "pinky": (0.077, -0.031, 0.0)}
PHALANX = {"index": (0.040, 0.025), "middle": (0.045, 0.029), "ring": (0.042, 0.027), "pinky": (0.033, 0.020)}
THUMB_CMC = (0.022, 0.020, 0.012)
THUMB_DIRS = ((0.65, 0.70, 0.30), (0.80, 0.55, 0.20))  # CMC->MCP, MCP->IP at rest (normalised below)
THUMB_LEN = (0.040, 0.032)


def hand_axes(side: str) -> np.ndarray:
    """Columns a, t, n of the anchor T-pose hand frame in world axes."""
    a = np.array([1.0, 0, 0]) if side == "left" else np.array([-1.0, 0, 0])
    return np.stack([a, np.array([0, 0, 1.0]), np.array([0, -1.0, 0])], 1)


def finger_rest_local() -> Dict[str, np.ndarray]:
    """Rest positions (wrist-relative, hand coordinates a/t/n) of the 15 finger joints
    of one hand, keyed by 'index1'..'thumb3'."""
    out = {}
    for f in FINGERS:
        k = np.array(KNUCKLE[f])
        out[f + "1"] = k
        out[f + "2"] = k + np.array([PHALANX[f][0], 0, 0])
        out[f + "3"] = k + np.array([PHALANX[f][0] + PHALANX[f][1], 0, 0])
    c = np.array(THUMB_CMC)
    d0, d1 = (np.array(d) / np.linalg.norm(d) for d in THUMB_DIRS)
    out["thumb1"] = c
    out["thumb2"] = c + THUMB_LEN[0] * d0
    out["thumb3"] = out["thumb2"] + THUMB_LEN[1] * d1
    return out


def rest_positions() -> np.ndarray:
    """Anchor rest (T-pose) joint positions [52, 3], pelvis at the origin."""
    p = np.zeros((J, 3))
    for j in range(BODY):
        p[j] = SMPL_BODY_OFFSETS[j] + (p[PARENTS[j]] if PARENTS[j] >= 0 else 0)
    local = finger_rest_local()
    for side, wrist in (("left", 20), ("right", 21)):
        ax = hand_axes(side)
        for k, v in local.items():
            p[IDX[f"{side}_{k}"]] = p[wrist] + ax @ v
    return p


def rest_offsets() -> np.ndarray:
    """Anchor rest offsets [52, 3] (child - parent; joint 0 is zero)."""
    p = rest_positions()
    o = np.zeros_like(p)
    for j in range(1, J):
        o[j] = p[j] - p[PARENTS[j]]
    return o


REST_OFFSETS = rest_offsets()
REST_DIRS = np.zeros_like(REST_OFFSETS)
REST_DIRS[1:] = REST_OFFSETS[1:] / np.linalg.norm(REST_OFFSETS[1:], axis=1, keepdims=True)
MIRROR = [IDX[n.replace("left", "#").replace("right", "left").replace("#", "right")] for n in NAMES]

# --------------------------------------------------------------------------- source conventions

_BODY_KEYS = ["pelvis", "hip", "knee", "ankle", "foot", "clavicle", "shoulder", "elbow", "wrist", "neck", "head"]


def _sided(l: Dict[str, str], mirror) -> Dict[str, str]:
    return {**{"left_" + k: v for k, v in l.items()}, **{"right_" + k: mirror(v) for k, v in l.items()}}


def _lr(v: str) -> str:  # LeftArm -> RightArm, LThumb -> RThumb, lShldr -> rShldr, Foot.L -> Foot.R, leg_L_1 -> leg_R_1
    if ".L" in v:
        return v.replace(".L", ".R")
    if "_L_" in v:
        return v.replace("_L_", "_R_")
    if v.startswith("Left"):
        return "Right" + v[4:]
    if v[0] in "Ll":
        return {"L": "R", "l": "r"}[v[0]] + v[1:]
    raise ValueError(v)


# Per convention: the root, neck, head, and per-side joints. hand_tip / thumb orient
# the procedural hand (see handmodel); None falls back to the forearm direction / +Z.
CONVENTIONS = {
    "cmu_mb": dict(root="Hips", neck="Neck1", head="Head", side=dict(
        hip="LeftUpLeg", knee="LeftLeg", ankle="LeftFoot", foot="LeftToeBase", clavicle="LeftShoulder",
        shoulder="LeftArm", elbow="LeftForeArm", wrist="LeftHand", hand_tip="LeftHandIndex1", thumb="LThumb_end")),
    "cmu_max": dict(root="Hips", neck="Neck", head="Head", side=dict(
        hip="LeftHip", knee="LeftKnee", ankle="LeftAnkle", foot="LeftToe", clavicle="LeftCollar",
        shoulder="LeftShoulder", elbow="LeftElbow", wrist="LeftWrist", hand_tip="LFingers", thumb="LThumb_end")),
    "daz": dict(root="hip", neck="neck", head="head", side=dict(
        hip="lThigh", knee="lShin", ankle="lFoot", foot="lFoot_end", clavicle="lCollar", shoulder="lShldr",
        elbow="lForeArm", wrist="lHand", hand_tip="lMid1", thumb="lThumb2")),
    "m21": dict(root="Hips", neck="Neck1", head="Head", side=dict(
        hip="LeftUpLeg", knee="LeftLeg", ankle="LeftFoot", foot="LeftToeBase", clavicle="LeftShoulder",
        shoulder="LeftArm", elbow="LeftForeArm", wrist="LeftHand", hand_tip=None, thumb=None)),
    "fair": dict(root="Hips", neck="Neck", head="Head", side=dict(
        hip="LeftUpLeg", knee="LeftLeg", ankle="LeftFoot", foot="LeftToeBase", clavicle="LeftShoulder",
        shoulder="LeftArm", elbow="LeftForeArm", wrist="LeftHand", hand_tip="LeftHandEnd", thumb="LeftHandThumb1")),
    # ASF/AMC (CMU Acclaim) as upe_train.asf / include/upe/io/asf_amc.hpp lay it out:
    # a joint at the start of each bone, so lfemur = hip, ltibia = knee, ...
    "asf": dict(root="root", neck="upperneck", head="head", side=dict(
        hip="lfemur", knee="ltibia", ankle="lfoot", foot="ltoes", clavicle="lclavicle", shoulder="lhumerus",
        elbow="lradius", wrist="lwrist", hand_tip="lfingers", thumb="lthumb_end")),
}
# glTF characters (upe_train.characters builds their skeletons: the skin's bind pose,
# IK helper bones dropped, "<Foot>_end" toe tips added where a rig has no toe). The
# correspondence is by joint name, checked against each bind pose (positions printed by
# `python3 -m upe_train.characters`). No clavicle joint (CesiumMan, RiggedFigure): the
# chest joint the arms hang from stands in for it, so the collar is 40% of the way from
# the chest to the shoulder. A missing hand child / thumb: the hand model's fallbacks.
GLTF_CONVENTIONS = {
    "CesiumMan": dict(root="Skeleton_torso_joint_1", neck="Skeleton_neck_joint_1", head="Skeleton_neck_joint_2",
                      side=dict(hip="leg_joint_L_1", knee="leg_joint_L_2", ankle="leg_joint_L_3", foot="leg_joint_L_5",
                                clavicle="torso_joint_3", shoulder="Skeleton_arm_joint_L__4_",
                                elbow="Skeleton_arm_joint_L__3_", wrist="Skeleton_arm_joint_L__2_", hand_tip=None,
                                thumb=None),
                      right=dict(hip="leg_joint_R_1", knee="leg_joint_R_2", ankle="leg_joint_R_3", foot="leg_joint_R_5",
                                 clavicle="torso_joint_3", shoulder="Skeleton_arm_joint_R",
                                 elbow="Skeleton_arm_joint_R__2_", wrist="Skeleton_arm_joint_R__3_", hand_tip=None,
                                 thumb=None)),
    "RiggedFigure": dict(root="torso_joint_1", neck="neck_joint_1", head="neck_joint_2", side=dict(
        hip="leg_joint_L_1", knee="leg_joint_L_2", ankle="leg_joint_L_3", foot="leg_joint_L_5", clavicle="torso_joint_3",
        shoulder="arm_joint_L_1", elbow="arm_joint_L_2", wrist="arm_joint_L_3", hand_tip=None, thumb=None),
        right=dict(hip="leg_joint_R_1", knee="leg_joint_R_2", ankle="leg_joint_R_3", foot="leg_joint_R_5",
                   clavicle="torso_joint_3", shoulder="arm_joint_R_1", elbow="arm_joint_R_2", wrist="arm_joint_R_3",
                   hand_tip=None, thumb=None)),
    "Quaternius_Robot": dict(root="Body", neck="Neck", head="Head", side=dict(
        hip="UpperLeg.L", knee="LowerLeg.L", ankle="Foot.L", foot="Foot.L_end", clavicle="Shoulder.L",
        shoulder="UpperArm.L", elbow="LowerArm.L", wrist="Palm2.L", hand_tip="Middle1.L", thumb="Thumb.L")),
    "Quaternius_Wizard": dict(root="Body", neck="Neck", head="Head", side=dict(
        hip="UpperLeg.L", knee="LowerLeg.L", ankle="Foot.L", foot="Foot.L_end", clavicle="Shoulder.L",
        shoulder="UpperArm.L", elbow="LowerArm.L", wrist="Fist.L", hand_tip="Fist1.L", thumb="Thumb2.L")),
    "Stamenov_girl": dict(root="Root", neck="Neck", head="Head", side=dict(
        hip="UpperLeg.L", knee="LowerLeg.L", ankle="Foot.L", foot="Foot.L_end", clavicle="Shoulder.L",
        shoulder="UpperArm.L", elbow="LowerArm.L", wrist="Palm.L", hand_tip=None, thumb=None)),
}
GLTF_MARKERS = {"CesiumMan": "Skeleton_torso_joint_1", "RiggedFigure": "arm_joint_L_1",
                "Quaternius_Robot": "Palm2.L", "Quaternius_Wizard": "Fist.L", "Stamenov_girl": "LowerSpine"}
CONVENTIONS.update(GLTF_CONVENTIONS)

SOURCE_JOINT_COUNTS = {"cmu_mb": 31, "cmu_max": 31, "daz": 43, "m21": 21, "fair": 27, "asf": 31}  # without end sites

SPINE_FRACTIONS = None  # filled below from the SMPL table


def _spine_fractions() -> np.ndarray:
    chain = [0, 3, 6, 9, 12]
    lens = [np.linalg.norm(SMPL_BODY_OFFSETS[j]) for j in chain[1:]]
    c = np.cumsum(lens)
    return c[:3] / c[3]


SPINE_FRACTIONS = _spine_fractions()
COLLAR_FRACTION = 0.4


def identify(names: List[str]) -> str:
    """The convention of a skeleton, from its joint names."""
    s = set(names)
    if "lThigh" in s and "abdomen" in s:
        return "daz"
    if "LeftKnee" in s and "Chest2" in s:
        return "cmu_max"
    if "LeftHandThumb1" in s:
        return "fair"
    if "LHipJoint" in s and "LeftFingerBase" in s:
        return "cmu_mb"
    if "LeftUpLeg" in s and "Neck1" in s and "LHipJoint" not in s:
        return "m21"
    if "lfemur" in s and "lhumerus" in s and "root" in s:
        return "asf"
    for conv, marker in GLTF_MARKERS.items():
        if marker in s:
            return conv
    raise ValueError(f"unknown skeleton convention ({len(names)} joints: {names[:6]}...)")


def _side_map(conv: str, side: str) -> Dict[str, Optional[str]]:
    if side == "right" and "right" in CONVENTIONS[conv]:  # names that are no mirror image (CesiumMan)
        return dict(CONVENTIONS[conv]["right"])
    m = CONVENTIONS[conv]["side"]
    return {k: (v if side == "left" or v is None else _lr(v)) for k, v in m.items()}


def source_joint(names: List[str], conv: str, side: str, key: str) -> int:
    v = _side_map(conv, side)[key]
    return -1 if v is None else names.index(v)


def body_weights(names: List[str], parents: List[int], rest_pos: np.ndarray, conv: Optional[str] = None) -> np.ndarray:
    """W [22, J_src]: anchor body joint i = sum_k W[i, k] * source joint k (see module doc)."""
    conv = conv or identify(names)
    c = CONVENTIONS[conv]
    W = np.zeros((BODY, len(names)))
    ix = names.index
    W[IDX["pelvis"], ix(c["root"])] = 1
    W[IDX["neck"], ix(c["neck"])] = 1
    W[IDX["head"], ix(c["head"])] = 1
    for side in ("left", "right"):
        s = _side_map(conv, side)
        for key, anchor_key in (("hip", "hip"), ("knee", "knee"), ("ankle", "ankle"), ("foot", "foot"),
                                ("shoulder", "shoulder"), ("elbow", "elbow"), ("wrist", "wrist")):
            W[IDX[f"{side}_{anchor_key}"], ix(s[key])] = 1
        cl, sh = ix(s["clavicle"]), ix(s["shoulder"])
        W[IDX[f"{side}_collar"], cl] += 1 - COLLAR_FRACTION
        W[IDX[f"{side}_collar"], sh] += COLLAR_FRACTION
    # spine: arc length along root -> neck
    chain = [ix(c["neck"])]
    while parents[chain[-1]] >= 0:
        chain.append(parents[chain[-1]])
    chain = chain[::-1]
    if chain[0] != ix(c["root"]):
        raise ValueError("neck is not below the root")
    seg = np.linalg.norm(np.diff(rest_pos[chain], axis=0), axis=1)
    cum = np.concatenate([[0], np.cumsum(seg)])
    for frac, name in zip(SPINE_FRACTIONS, ("spine1", "spine2", "spine3")):
        s = frac * cum[-1]
        k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
        while seg[k] < 1e-9 and k + 1 < len(seg):
            k += 1
        w = (s - cum[k]) / max(seg[k], 1e-12)
        W[IDX[name], chain[k]] += 1 - w
        W[IDX[name], chain[k + 1]] += w
    return W


def subject_offsets(anchor_pos: np.ndarray) -> np.ndarray:
    """Anchor rest offsets [52, 3] for a subject: median bone lengths over frames of
    ``anchor_pos`` [F, 52, 3] along the anchor's rest directions."""
    lens = np.linalg.norm(anchor_pos[:, 1:] - anchor_pos[:, PARENTS[1:]], axis=-1)
    out = np.zeros((J, 3))
    out[1:] = np.median(lens, axis=0)[:, None] * REST_DIRS[1:]
    return out


def positions_from_offsets(offsets: np.ndarray) -> np.ndarray:
    """Rest positions [..., 52, 3] from offsets [..., 52, 3] (pelvis at origin)."""
    p = np.zeros_like(offsets)
    for j in range(1, J):
        p[..., j, :] = p[..., PARENTS[j], :] + offsets[..., j, :]
    return p
