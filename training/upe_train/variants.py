"""BVH skeleton variants with exactly the world motion of the original take.

A robustness suite for ``upe-retarget``: a held-out BVH take is rewritten as other exporters would write it
(other joint frames, bones along X, split limb bones, fewer joints, extra helper joints, another up axis or
unit, six channels per joint, other joint names), in the file's own units and axes, so that every joint the
variant shares with the original moves exactly where the original moved it (up to a known world rotation R
and scale s for the axis/unit variants: variant world = s * R * truth world). The math is in
shared/notes/exact-variants.md; this module works on the FILE (not on a converted Motion) and writes BVH text.

Everything here is in file space and independent of upe_train.bvh's conversion:

* ``Rig``: per-frame local rotations L_j(t) [F, J, 3, 3] and local translations T_j(t) [F, J, 3] (the OFFSET,
  with position channels replacing components), per-joint rotation channel order and "has position channels".
  FK: G_j = G_p L_j, x_j = x_p + G_p T_j (root: G_r = L_r, x_r = T_r). BVH semantics: the local transform is
  translation then rotation = the product of the rotation channels in file order ("Zrotation Xrotation
  Yrotation" -> Rz Rx Ry; column vectors; degrees).
* ``matrix_to_euler``: exact inverse of ``rotations.euler_to_matrix`` for all six Tait-Bryan orders, robust at
  gimbal lock (the third angle is solved from the residual after the first, so the product always
  reconstructs the matrix to rounding, however ill-determined the individual angles are).
* ``write_bvh``: the text writer (values as %.9g, positional, never exponent notation; the original's values
  are written shortest-round-trip, i.e. exactly).
* The variants (``VARIANTS``), each ``f(rig, ctx, rng) -> Variant``; the joint map uses the names
  ``upe_train.bvh.parse`` gives (End Sites: ``<parent>_end``).

Semantic roles (``ROLES``: original name -> role per convention) drive the limb/spine/finger/arm choices and
the renamed variants (``SCHEMES``: role -> name per naming scheme; joints without a role get ``joint_<i>``).
"""

from __future__ import annotations

import json
import os
import re
import zlib
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import bvh as _bvh
from .rotations import euler_to_matrix

AXES = "XYZ"
ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
# +90 deg about X: file +Y -> +Z (a proper rotation).
M_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
APOSE_DEG = 45.0
VALUE_FMT = "%.9g"

# Metres per file unit of the shipped subsets (a path substring -> unit); the first match wins.
UNIT_TABLE: List[Tuple[str, float]] = [
    ("daz_friendly_salsa_beemsoft", 1.28), ("daz_beemsoft", 1.28),  # Daz cm x 1/128
    ("max_friendly/scaled_", 1.0), ("max_scaled_", 1.0),  # bvh11's rescaled files: metres
    ("daz_friendly", 0.01), ("daz_acrnn", 0.01), ("m21_reduced", 0.01), ("m21_", 0.01), ("accad", 0.01),
    ("mb_friendly_2010", 0.0254 / 0.45), ("mb2010_", 0.0254 / 0.45),
    ("max_friendly", 0.0254 / 0.45), ("max_131", 0.0254 / 0.45),
]
UNIT_VARIANTS = {"millimetres": 0.001, "inches": 0.0254}


def unit_for_path(path: str) -> Optional[float]:
    """Metres per file unit of a shipped file (UNIT_TABLE), None when unknown (e.g. FAIR's ~4 cm units)."""
    p = path.replace(os.sep, "/")
    for key, unit in UNIT_TABLE:
        if key in p:
            return unit
    return None


# ---------------------------------------------------------------------------------------------------------
# Euler angles


def matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices [..., 3, 3] -> BVH Euler angles [..., 3] in DEGREES, in file order, such that
    ``euler_to_matrix(angles, order)`` = R_order[0] R_order[1] R_order[2] reproduces R.

    The order (a, b, c) is reduced to XYZ by the permutation P = [e_a e_b e_c]: Q = P^T R P is
    Rx(α') Ry(β') Rz(γ') with (α, β, γ) = ±(α', β', γ') (minus when P is a reflection). For XYZ:
    α = atan2(-Q12, Q22), β = atan2(Q02, hypot(Q00, Q01)), and γ from Rx(α)^T Q = Ry(β) Rz(γ), whose row 1 is
    (sin γ, cos γ, 0): γ = atan2(cα Q10 + sα Q20, cα Q11 + sα Q21). Near gimbal lock (cos β -> 0) α is
    ill-determined, but γ absorbs its error, so the product is still exact to rounding."""
    R = np.asarray(R, dtype=np.float64)
    if len(order) != 3 or sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"not a Tait-Bryan order: {order!r}")
    P = np.zeros((3, 3))
    for col, ax in enumerate(order):
        P[AXES.index(ax), col] = 1.0
    Q = P.T @ R @ P
    alpha = np.arctan2(-Q[..., 1, 2], Q[..., 2, 2])
    beta = np.arctan2(Q[..., 0, 2], np.hypot(Q[..., 0, 0], Q[..., 0, 1]))
    ca, sa = np.cos(alpha), np.sin(alpha)
    gamma = np.arctan2(ca * Q[..., 1, 0] + sa * Q[..., 2, 0], ca * Q[..., 1, 1] + sa * Q[..., 2, 1])
    ang = np.stack([alpha, beta, gamma], -1)
    if np.linalg.det(P) < 0:
        ang = -ang
    return np.rad2deg(ang)


def euler_error(R: np.ndarray, order: str) -> float:
    """max |euler_to_matrix(matrix_to_euler(R)) - R| (a self-check)."""
    return float(np.max(np.abs(euler_to_matrix(matrix_to_euler(R, order), order) - R), initial=0.0))


def axis_angle(axis: np.ndarray, deg) -> np.ndarray:
    """Rotation(s) about a unit-ish axis by deg (scalar or [F]) -> [3, 3] or [F, 3, 3]."""
    k = np.asarray(axis, np.float64)
    k = k / np.linalg.norm(k)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = np.deg2rad(np.asarray(deg, np.float64))[..., None, None]
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a to direction b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    s, c = np.linalg.norm(v), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        return axis_angle(perp, 180.0)
    return axis_angle(v, np.rad2deg(np.arctan2(s, c)))


# ---------------------------------------------------------------------------------------------------------
# The rig (file space)


@dataclass
class Rig:
    names: List[str]  # End Sites: "<parent>_end" (as upe_train.bvh.parse names them)
    parents: List[int]
    offsets: np.ndarray  # [J, 3] OFFSET as written
    is_end: np.ndarray  # [J] bool
    rot: np.ndarray  # [F, J, 3, 3] local rotation (identity for End Sites)
    trans: np.ndarray  # [F, J, 3] local translation (= offset unless the joint has position channels)
    pos_ch: List[bool]  # has Xposition Yposition Zposition channels
    order: List[str]  # rotation channel order ("" = no rotation channels)
    frame_time: float
    src: List[Optional[int]]  # index of the joint of the truth skeleton it is (None: none)

    @property
    def J(self) -> int:
        return len(self.names)

    @property
    def F(self) -> int:
        return self.rot.shape[0]

    def copy(self) -> "Rig":
        return Rig(list(self.names), list(self.parents), self.offsets.copy(), self.is_end.copy(), self.rot.copy(),
                   self.trans.copy(), list(self.pos_ch), list(self.order), self.frame_time, list(self.src))

    def children(self) -> List[List[int]]:
        ch: List[List[int]] = [[] for _ in self.names]
        for j, p in enumerate(self.parents):
            if p >= 0:
                ch[p].append(j)
        return ch

    def subtree(self, j: int) -> List[int]:
        ch, out, i = self.children(), [j], 0
        while i < len(out):
            out += ch[out[i]]
            i += 1
        return out

    def index(self, name: str) -> int:
        return self.names.index(name)

    def select(self, keep: Sequence[int]) -> "Rig":
        """The joints ``keep`` (in that order; parents must be kept and come first)."""
        new_of = {j: i for i, j in enumerate(keep)}
        keep = list(keep)
        return Rig([self.names[j] for j in keep], [new_of[self.parents[j]] if self.parents[j] >= 0 else -1 for j in keep],
                   self.offsets[keep].copy(), self.is_end[keep].copy(), self.rot[:, keep].copy(), self.trans[:, keep].copy(),
                   [self.pos_ch[j] for j in keep], [self.order[j] for j in keep], self.frame_time,
                   [self.src[j] for j in keep])

    def dfs_sorted(self) -> "Rig":
        """Depth-first preorder (children by index), the order a BVH file lists joints in."""
        ch, out = self.children(), []
        stack = [j for j in range(self.J) if self.parents[j] < 0][::-1]
        while stack:
            j = stack.pop()
            out.append(j)
            stack += ch[j][::-1]
        return self.select(out)

    def append(self, name: str, parent: int, offset, rot=None, trans=None, pos_ch=False, order="", is_end=False,
               src=None) -> int:
        """Adds a joint (index J); rot [F, 3, 3] (identity when None), trans [F, 3] (the offset when None)."""
        F = self.F
        offset = np.asarray(offset, np.float64)
        r = np.broadcast_to(np.eye(3), (F, 3, 3)) if rot is None else np.asarray(rot)
        t = np.broadcast_to(offset, (F, 3)) if trans is None else np.asarray(trans)
        self.names.append(name), self.parents.append(parent), self.pos_ch.append(pos_ch), self.order.append(order)
        self.src.append(src)
        self.offsets = np.concatenate([self.offsets, offset[None]])
        self.is_end = np.concatenate([self.is_end, [is_end]])
        self.rot = np.concatenate([self.rot, r[:, None]], 1)
        self.trans = np.concatenate([self.trans, t[:, None]], 1)
        return self.J - 1

    def end_names(self) -> List[str]:
        """Names as upe_train.bvh.parse will give them (End Sites renamed after their parent)."""
        return [self.names[self.parents[j]] + "_end" if self.is_end[j] else self.names[j] for j in range(self.J)]


def rig_from_raw(raw: _bvh.RawBvh, frames: Optional[int] = None) -> Rig:
    sk = raw.skeleton
    data = raw.data if frames is None else raw.data[:frames]
    F, J = data.shape[0], sk.joint_count
    rot = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
    trans = np.broadcast_to(sk.offsets, (F, J, 3)).copy()
    pos_ch, order = [], []
    col = 0
    for j, ch in enumerate(raw.channels):
        vals = data[:, col: col + len(ch)]
        col += len(ch)
        rn = [i for i, c in enumerate(ch) if c.lower().endswith("rotation")]
        pn = [i for i, c in enumerate(ch) if c.lower().endswith("position")]
        o = "".join(ch[i][0].upper() for i in rn)
        if rn:
            rot[:, j] = euler_to_matrix(vals[:, rn], o)
        for i in pn:
            trans[:, j, AXES.index(ch[i][0].upper())] = vals[:, i]
        pos_ch.append(bool(pn))
        order.append(o)
    return Rig(list(sk.names), list(sk.parents), sk.offsets.copy(), sk.is_end_site.copy(), rot, trans, pos_ch,
               order, raw.frame_time, list(range(J)))


def raw_local(raw: _bvh.RawBvh) -> Tuple[np.ndarray, np.ndarray]:
    r = rig_from_raw(raw)
    return r.rot, r.trans


def fk_local(parents: Sequence[int], rot: np.ndarray, trans: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """World positions [F, J, 3] and rotations [F, J, 3, 3] (parents precede children)."""
    F, J = rot.shape[:2]
    gpos, grot = np.zeros((F, J, 3)), np.zeros((F, J, 3, 3))
    for j, p in enumerate(parents):
        if p < 0:
            gpos[:, j], grot[:, j] = trans[:, j], rot[:, j]
        else:
            gpos[:, j] = gpos[:, p] + np.einsum("fab,fb->fa", grot[:, p], trans[:, j])
            grot[:, j] = grot[:, p] @ rot[:, j]
    return gpos, grot


def fk_raw(raw: _bvh.RawBvh) -> Tuple[np.ndarray, np.ndarray]:
    """Raw FK in file units/axes of a parsed file: world positions [F, J, 3], rotations [F, J, 3, 3]."""
    rot, trans = raw_local(raw)
    return fk_local(raw.skeleton.parents, rot, trans)


def fk_rig(rig: Rig) -> Tuple[np.ndarray, np.ndarray]:
    return fk_local(rig.parents, rig.rot, rig.trans)


def rest_positions(parents: Sequence[int], offsets: np.ndarray) -> np.ndarray:
    """World positions of the rest pose (all rotations identity, translations = OFFSETs) [J, 3]."""
    x = np.zeros((len(parents), 3))
    for j, p in enumerate(parents):
        x[j] = offsets[j] + (x[p] if p >= 0 else 0.0)
    return x


# ---------------------------------------------------------------------------------------------------------
# Writer


def _fmt_values(values, exact: bool) -> List[str]:
    """Positional decimal strings (never exponent notation): %.9g, or the shortest exact round trip (repr)
    when ``exact``."""
    out = []
    for v in np.asarray(values, np.float64).ravel().tolist():
        if not np.isfinite(v):
            raise ValueError("non-finite value")
        s = repr(v) if exact else VALUE_FMT % v
        if "e" in s:
            if exact:
                s = np.format_float_positional(v, unique=True, trim="-")
            elif abs(v) < 1.0:
                s = ("%.15f" % v).rstrip("0").rstrip(".")
            else:
                s = "%.1f" % v
        if s in ("-0", "-0.0"):
            s = "0"
        out.append(s)
    return out


def write_bvh(names: Sequence[str], parents: Sequence[int], offsets: np.ndarray, is_end: Sequence[bool],
              channels: Sequence[Sequence[str]], frame_time: float, data: np.ndarray, exact: bool = False) -> str:
    """BVH text; the joints must be in depth-first preorder (Rig.dfs_sorted)."""
    J = len(names)
    ch_of = [[] for _ in range(J)]
    for j, p in enumerate(parents):
        if p >= 0:
            ch_of[p].append(j)
    for j, p in enumerate(parents):
        if p >= j:
            raise ValueError("joints not in preorder")
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        off = " ".join(_fmt_values(offsets[j], exact))
        if is_end[j]:
            lines.extend([f"{ind}End Site", f"{ind}{{", f"{ind}\tOFFSET {off}", f"{ind}}}"])
            return
        if re.search(r"\s", names[j]) or not names[j]:
            raise ValueError(f"joint name {names[j]!r} cannot be written")
        lines.append(f"{ind}{'ROOT' if parents[j] < 0 else 'JOINT'} {names[j]}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}\tOFFSET {off}")
        lines.append(f"{ind}\tCHANNELS {len(channels[j])}" + "".join(" " + c for c in channels[j]))
        for c in ch_of[j]:
            emit(c, depth + 1)
        lines.append(f"{ind}}}")

    for r in [j for j in range(J) if parents[j] < 0]:
        emit(r, 0)
    data = np.asarray(data, np.float64)
    lines += ["MOTION", f"Frames: {data.shape[0]}", "Frame Time: " + _fmt_values([frame_time], True)[0]]
    for row in data:
        lines.append(" ".join(_fmt_values(row, exact)))
    return "\n".join(lines) + "\n"


def raw_text(raw: _bvh.RawBvh, frames: Optional[int] = None) -> str:
    """The parsed file re-written with its own channels and values (exactly), frames [0, frames)."""
    sk = raw.skeleton
    data = raw.data if frames is None else raw.data[:frames]
    return write_bvh(sk.names, sk.parents, sk.offsets, sk.is_end_site, raw.channels, raw.frame_time, data, exact=True)


def _write_order(order: str) -> str:
    return order if len(order) == 3 and sorted(order) == ["X", "Y", "Z"] else "ZXY"


def rig_channels(rig: Rig, check: float = 1e-9) -> Tuple[List[List[str]], np.ndarray]:
    """Channel names per joint and the frame data [F, C]: positions (if any) then the rotation as Euler angles
    in the joint's order. Raises if a rotation cannot be written exactly (a self-check of the conversion)."""
    chans, cols = [], []
    eye = np.eye(3)
    for j in range(rig.J):
        if rig.is_end[j]:
            chans.append([])
            continue
        ch = []
        if rig.pos_ch[j]:
            ch += ["Xposition", "Yposition", "Zposition"]
            cols.append(rig.trans[:, j])
        o = rig.order[j]
        if not o and np.allclose(rig.rot[:, j], eye, atol=1e-14, rtol=0):
            chans.append(ch)  # no rotation channels and none needed
            continue
        if len(o) == 3 and sorted(o) == ["X", "Y", "Z"]:
            pass
        else:
            o = _write_order(o)
        ang = matrix_to_euler(rig.rot[:, j], o)
        err = np.max(np.abs(euler_to_matrix(ang, o) - rig.rot[:, j]), initial=0.0)
        if err > check:
            raise AssertionError(f"Euler conversion of {rig.names[j]} off by {err}")
        ch += [f"{a}rotation" for a in o]
        cols.append(ang)
        chans.append(ch)
    data = np.concatenate(cols, 1) if cols else np.zeros((rig.F, 0))
    return chans, data


def rig_text(rig: Rig) -> str:
    rig = rig.dfs_sorted()
    chans, data = rig_channels(rig)
    offs = rig.offsets.copy()
    return write_bvh(rig.names, rig.parents, offs, rig.is_end, chans, rig.frame_time, data)


# ---------------------------------------------------------------------------------------------------------
# Conventions and roles

SIDES = (("l", "Left", "L"), ("r", "Right", "R"))


def _sided(pairs: Sequence[Tuple[str, str]]) -> Dict[str, str]:
    out = {}
    for name_fmt, role in pairs:
        out[name_fmt.format(s="l", S="Left", X="L", x="l")] = role + "_l"
        out[name_fmt.format(s="r", S="Right", X="R", x="r")] = role + "_r"
    return out


def _roles_daz() -> Dict[str, str]:
    r = {"hip": "hips", "abdomen": "spine1", "chest": "spine2", "neck": "neck", "head": "head",
         "leftEye": "eye_l", "rightEye": "eye_r"}
    pairs = [("{s}Collar", "clavicle"), ("{s}Shldr", "upperarm"), ("{s}ForeArm", "forearm"), ("{s}Hand", "hand"),
             ("{s}Buttock", "hipjoint"), ("{s}Thigh", "thigh"), ("{s}Shin", "shin"), ("{s}Foot", "foot")]
    for f, role in (("Thumb", "thumb"), ("Index", "index"), ("Mid", "middle"), ("Ring", "ring"), ("Pinky", "pinky")):
        for k in (1, 2, 3):
            pairs.append((f"{{s}}{f}{k}", f"{role}{k}"))
    r.update(_sided(pairs))
    return r


def _roles_cmu_mb() -> Dict[str, str]:
    r = {"Hips": "hips", "LowerBack": "spine1", "Spine": "spine2", "Spine1": "spine3", "Neck": "neck",
         "Neck1": "neck2", "Head": "head"}
    r.update(_sided([("{X}HipJoint", "hipjoint"), ("{S}UpLeg", "thigh"), ("{S}Leg", "shin"), ("{S}Foot", "foot"),
                     ("{S}ToeBase", "toe"), ("{S}Shoulder", "clavicle"), ("{S}Arm", "upperarm"),
                     ("{S}ForeArm", "forearm"), ("{S}Hand", "hand"), ("{S}FingerBase", "fingerbase"),
                     ("{S}HandIndex1", "index1"), ("{X}Thumb", "thumb1")]))
    return r


def _roles_m21() -> Dict[str, str]:
    r = {"Hips": "hips", "Spine": "spine1", "Spine1": "spine2", "Neck1": "neck", "Head": "head"}
    r.update(_sided([("{S}UpLeg", "thigh"), ("{S}Leg", "shin"), ("{S}Foot", "foot"), ("{S}ToeBase", "toe"),
                     ("{S}Shoulder", "clavicle"), ("{S}Arm", "upperarm"), ("{S}ForeArm", "forearm"),
                     ("{S}Hand", "hand")]))
    return r


def _roles_cmu_max() -> Dict[str, str]:
    r = {"Hips": "hips", "lowerback": "spine1", "Chest": "spine2", "Chest2": "spine3", "lowerneck": "neck",
         "Neck": "neck2", "Head": "head"}
    r.update(_sided([("{X}HipJoint", "hipjoint"), ("{S}Hip", "thigh"), ("{S}Knee", "shin"), ("{S}Ankle", "foot"),
                     ("{S}Toe", "toe"), ("{S}Collar", "clavicle"), ("{S}Shoulder", "upperarm"),
                     ("{S}Elbow", "forearm"), ("{S}Wrist", "hand"), ("{x}hand", "palm"), ("{X}Fingers", "fingers"),
                     ("{X}Thumb", "thumb1")]))
    return r


def _roles_fair() -> Dict[str, str]:
    r = {"Hips": "hips", "Spine": "spine1", "Spine1": "spine2", "Spine2": "spine3", "Spine3": "spine4",
         "Neck": "neck", "Head": "head"}
    r.update(_sided([("{S}UpLeg", "thigh"), ("{S}Leg", "shin"), ("{S}Foot", "foot"), ("{S}ToeBase", "toe"),
                     ("{S}Shoulder", "clavicle"), ("{S}Arm", "upperarm"), ("{S}ForeArm", "forearm"),
                     ("{S}Hand", "hand"), ("{S}HandEnd", "handend"), ("{S}HandThumb1", "thumb1")]))
    return r


def _roles_accad() -> Dict[str, str]:
    r = {"Hips": "hips", "ToSpine": "spine1", "Spine": "spine2", "Spine1": "spine3", "Neck": "neck", "Head": "head"}
    r.update(_sided([("{S}UpLeg", "thigh"), ("{S}Leg", "shin"), ("{S}Foot", "foot"), ("{S}ToeBase", "toe"),
                     ("{S}Shoulder", "clavicle"), ("{S}Arm", "upperarm"), ("{S}ForeArm", "forearm"),
                     ("{S}Hand", "hand")]))
    return r


# convention -> original joint name -> role. Roles: hips, spine1.. (root to neck), neck, neck2, head,
# eye_*, and per side (_l/_r) hipjoint, thigh, shin, foot, toe, clavicle, upperarm, forearm, hand, fingers
# (thumbN, indexN, middleN, ringN, pinkyN; fingerbase/fingers/palm/handend have no name in the schemes).
ROLES: Dict[str, Dict[str, str]] = {
    "daz": _roles_daz(), "cmu_mb": _roles_cmu_mb(), "m21": _roles_m21(), "cmu_max": _roles_cmu_max(),
    "fair": _roles_fair(), "accad": _roles_accad(),
}
FINGER_ROLES = ("thumb", "index", "middle", "ring", "pinky", "fingerbase", "fingers")


def detect_convention(names: Sequence[str]) -> Optional[str]:
    n = set(names)
    if {"abdomen", "lShldr", "rShldr"} <= n:
        return "daz"
    if {"LHipJoint", "LeftUpLeg", "LowerBack"} <= n:
        return "cmu_mb"
    if {"LeftHip", "LeftKnee", "lowerback"} <= n:
        return "cmu_max"
    if {"Spine3", "LeftHandThumb1", "LeftUpLeg"} <= n:
        return "fair"
    if {"ToSpine", "LeftUpLeg"} <= n:
        return "accad"
    if {"Neck1", "LeftUpLeg", "Spine1"} <= n and "LHipJoint" not in n:
        return "m21"
    return None


def _finger_name(fmt: str, role: str) -> Optional[str]:
    m = re.fullmatch(r"(thumb|index|middle|ring|pinky)(\d)_(l|r)", role)
    if not m:
        return None
    f, k, s = m.group(1), int(m.group(2)), m.group(3)
    return fmt(f, k, s)


def _scheme_mixamo(role: str, spine: List[str]) -> Optional[str]:
    side = {"l": "Left", "r": "Right"}
    fixed = {"hips": "Hips", "neck": "Neck", "head": "Head"}
    per = {"eye": "{S}Eye", "clavicle": "{S}Shoulder", "upperarm": "{S}Arm", "forearm": "{S}ForeArm",
           "hand": "{S}Hand", "thigh": "{S}UpLeg", "shin": "{S}Leg", "foot": "{S}Foot", "toe": "{S}ToeBase"}
    fing = {"thumb": "Thumb", "index": "Index", "middle": "Middle", "ring": "Ring", "pinky": "Pinky"}
    n = _scheme_common(role, spine, ["Spine", "Spine1", "Spine2"], fixed, per, side,
                       lambda f, k, s: f"{side[s]}Hand{fing[f]}{k}")
    return None if n is None else "mixamorig:" + n


def _scheme_unreal(role: str, spine: List[str]) -> Optional[str]:
    side = {"l": "l", "r": "r"}
    fixed = {"hips": "pelvis", "neck": "neck_01", "neck2": "neck_02", "head": "head"}
    per = {"clavicle": "clavicle_{S}", "upperarm": "upperarm_{S}", "forearm": "lowerarm_{S}", "hand": "hand_{S}",
           "thigh": "thigh_{S}", "shin": "calf_{S}", "foot": "foot_{S}", "toe": "ball_{S}"}
    return _scheme_common(role, spine, [f"spine_{k:02d}" for k in range(1, 6)], fixed, per, side,
                          lambda f, k, s: f"{f}_{k:02d}_{s}")


def _scheme_blender(role: str, spine: List[str]) -> Optional[str]:
    side = {"l": "L", "r": "R"}
    fixed = {"hips": "hips", "neck": "neck", "neck2": "neck.001", "head": "head"}
    per = {"eye": "eye.{S}", "clavicle": "shoulder.{S}", "upperarm": "upper_arm.{S}", "forearm": "forearm.{S}",
           "hand": "hand.{S}", "thigh": "thigh.{S}", "shin": "shin.{S}", "foot": "foot.{S}", "toe": "toe.{S}"}
    return _scheme_common(role, spine, ["spine", "spine.001", "spine.002", "spine.003", "spine.004"], fixed, per,
                          side, lambda f, k, s: f"{'thumb' if f == 'thumb' else 'f_' + f}.{k:02d}.{side[s]}")


def _scheme_daz(role: str, spine: List[str]) -> Optional[str]:
    side = {"l": "l", "r": "r"}
    fixed = {"hips": "hip", "neck": "neckLower", "neck2": "neckUpper", "head": "head"}
    per = {"eye": "{S}Eye", "clavicle": "{S}Collar", "upperarm": "{S}ShldrBend", "forearm": "{S}ForearmBend",
           "hand": "{S}Hand", "thigh": "{S}ThighBend", "shin": "{S}Shin", "foot": "{S}Foot", "toe": "{S}Toe"}
    n = len(spine)
    chain = {1: ["abdomenLower"], 2: ["abdomenLower", "chestUpper"],
             3: ["abdomenLower", "abdomenUpper", "chestUpper"]}.get(
        n, ["abdomenLower", "abdomenUpper", "chestLower", "chestUpper"])
    fing = {"thumb": "Thumb", "index": "Index", "middle": "Mid", "ring": "Ring", "pinky": "Pinky"}
    return _scheme_common(role, spine, chain, fixed, per, side, lambda f, k, s: f"{s}{fing[f]}{k}")


def _scheme_common(role, spine, chain, fixed, per, side, finger) -> Optional[str]:
    if role in fixed:
        return fixed[role]
    m = re.fullmatch(r"spine(\d)", role)
    if m:
        k = int(m.group(1)) - 1
        return chain[k] if k < len(chain) else None
    m = re.fullmatch(r"([a-z]+)_(l|r)", role)
    if m and m.group(1) in per:
        return per[m.group(1)].format(S=side[m.group(2)])
    return _finger_name(finger, role)


# scheme -> f(role, spine roles of the base) -> name or None (a neutral joint_<i>)
SCHEMES: Dict[str, Callable[[str, List[str]], Optional[str]]] = {
    "mixamo": _scheme_mixamo, "unreal": _scheme_unreal, "blender": _scheme_blender, "daz_names": _scheme_daz,
}


# ---------------------------------------------------------------------------------------------------------
# Variants


@dataclass
class Context:
    convention: Optional[str]
    unit_m: Optional[float]  # metres per file unit of the original
    roles: Dict[str, str]  # original joint name -> role (empty if the convention is unknown)

    def joint(self, rig: Rig, role: str) -> Optional[int]:
        for name, r in self.roles.items():
            if r == role and name in rig.names:
                return rig.index(name)
        return None

    def need(self, rig: Rig, role: str) -> int:
        j = self.joint(rig, role)
        if j is None:
            raise NotApplicable(f"no joint with role {role!r} (convention {self.convention})")
        return j

    def spine(self, rig: Rig) -> List[int]:
        out, k = [], 1
        while (j := self.joint(rig, f"spine{k}")) is not None:
            out.append(j)
            k += 1
        return out


class NotApplicable(Exception):
    """The variant does not apply to this skeleton (e.g. no_fingers without fingers)."""


@dataclass
class Variant:
    name: str
    rig: Rig
    truth: Optional[Rig] = None  # None: the original
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    scale: float = 1.0
    unit_m: Optional[float] = None
    notes: str = ""


def reorient(rig: Rig, C: np.ndarray) -> Rig:
    """G'_j = G_j C_j: L'_j = C_p^T L_j C_j (root L_r C_r), T'_j = C_p^T T_j (root unchanged). End Sites take
    their parent's C (their rotation stays the identity)."""
    out = rig.copy()
    C = C.copy()
    for j in range(rig.J):
        if rig.is_end[j]:
            C[j] = C[rig.parents[j]]
    for j, p in enumerate(rig.parents):
        Cp = C[p] if p >= 0 else np.eye(3)
        out.rot[:, j] = Cp.T @ rig.rot[:, j] @ C[j]
        if p >= 0:
            out.trans[:, j] = rig.trans[:, j] @ Cp  # (Cp^T t) as a row
            out.offsets[j] = Cp.T @ rig.offsets[j]
    return out


def v_turned(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    """Every joint frame turned by a random constant C_j; random Euler orders per joint."""
    C = np.stack([random_rotation(rng) for _ in range(rig.J)])
    out = reorient(rig, C)
    out.order = [o if rig.is_end[j] else ORDERS[rng.integers(6)] for j, o in enumerate(rig.order)]
    return Variant("turned", out, notes="C_j random; Euler orders random per joint")


def v_bones_x(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    """C_j with first column along the first child with a nonzero offset: that child's offset becomes
    (|o|, 0, 0); the twist about the bone is random. Joints without such a child keep C = I."""
    ch = rig.children()
    C = np.broadcast_to(np.eye(3), (rig.J, 3, 3)).copy()
    for j in range(rig.J):
        if rig.is_end[j]:
            continue
        kids = [c for c in ch[j] if np.linalg.norm(rig.offsets[c]) > 1e-9]
        if not kids:
            continue
        d = rig.offsets[kids[0]] / np.linalg.norm(rig.offsets[kids[0]])
        u = rng.normal(size=3)
        u -= np.dot(u, d) * d
        u /= np.linalg.norm(u)
        C[j] = np.stack([d, u, np.cross(d, u)], 1)
    return Variant("bones_x", reorient(rig, C), notes="child bone along +X in the rest; random twist")


def v_split(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    """Upper arm, forearm, thigh and shin (both sides) split at the midpoint: joint <p>_mid between p and j,
    L = I, T = T_j / 2, and T'_j = T_j / 2."""
    cut = {ctx.need(rig, f"{r}_{s}") for r in ("forearm", "hand", "shin", "foot") for s in "lr"}
    F = rig.F
    # built in preorder: the new joint sits where j was
    new = Rig([], [], np.zeros((0, 3)), np.zeros(0, bool), np.zeros((F, 0, 3, 3)), np.zeros((F, 0, 3)), [], [],
              rig.frame_time, [])
    new_of: Dict[int, int] = {}
    for j in range(rig.J):
        p = new_of[rig.parents[j]] if rig.parents[j] >= 0 else -1
        if j in cut:
            pn = rig.names[rig.parents[j]]
            p = new.append(pn + "_mid", p, rig.offsets[j] / 2, None, rig.trans[:, j] / 2, rig.pos_ch[j],
                           _write_order(rig.order[rig.parents[j]]), False, None)
            new_of[j] = new.append(rig.names[j], p, rig.offsets[j] / 2, rig.rot[:, j], rig.trans[:, j] / 2,
                                   rig.pos_ch[j], rig.order[j], bool(rig.is_end[j]), rig.src[j])
        else:
            new_of[j] = new.append(rig.names[j], p, rig.offsets[j], rig.rot[:, j], rig.trans[:, j], rig.pos_ch[j],
                                   rig.order[j], bool(rig.is_end[j]), rig.src[j])
    return Variant("split", new, notes="limb bones split at the midpoint (<parent>_mid)")


def _remove_subtrees(rig: Rig, roots: Sequence[int]) -> Rig:
    drop = set()
    for r in roots:
        drop.update(rig.subtree(r))
    ch = rig.children()
    out = rig.select([j for j in range(rig.J) if j not in drop])
    # a joint left without children gets an End Site where its first removed child was
    for j in range(rig.J):
        if j in drop or rig.is_end[j] or not ch[j] or any(c not in drop for c in ch[j]):
            continue
        out.append(rig.names[j] + "_end", out.index(rig.names[j]), rig.offsets[ch[j][0]], is_end=True)
    return out.dfs_sorted()


def v_no_fingers(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    roots = []
    for j in range(rig.J):
        role = ctx.roles.get(rig.names[j], "")
        prole = ctx.roles.get(rig.names[rig.parents[j]], "") if rig.parents[j] >= 0 else ""
        if role.startswith(FINGER_ROLES) and not prole.startswith(FINGER_ROLES):
            roots.append(j)
    if not roots:
        raise NotApplicable("no fingers")
    return Variant("no_fingers", _remove_subtrees(rig, roots), notes="finger chains removed: "
                   + ", ".join(rig.names[j] for j in roots))


def stiffen(rig: Rig, k: int) -> Rig:
    """L_k := I, children L_c := L_k L_c (every global rotation kept)."""
    out = rig.copy()
    for c in rig.children()[k]:
        out.rot[:, c] = rig.rot[:, k] @ rig.rot[:, c]
    out.rot[:, k] = np.eye(3)
    if not out.order[k]:
        out.order[k] = "ZXY"
    return out


def v_fewer_spine(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    """The middle spine joint k removed: children hang from k's parent with T'_c = T_k + T_c and
    L'_c = L_k L_c; exact against the stiffened original (the truth file)."""
    sp = ctx.spine(rig)
    if len(sp) < 2:
        raise NotApplicable("fewer than two spine joints")
    k = sp[(len(sp) - 1) // 2]
    if any(rig.is_end[c] for c in rig.children()[k]):
        raise NotApplicable(f"{rig.names[k]} has an End Site")
    truth = stiffen(rig, k)
    out = truth.copy()
    kids = rig.children()[k]
    for c in kids:
        out.parents[c] = rig.parents[k]
        out.trans[:, c] = rig.trans[:, k] + rig.trans[:, c]
        out.offsets[c] = rig.trans[0, k] + rig.trans[0, c] if (rig.pos_ch[k] or rig.pos_ch[c]) else \
            rig.offsets[k] + rig.offsets[c]
        out.pos_ch[c] = rig.pos_ch[k] or rig.pos_ch[c]
        if not out.order[c]:
            out.order[c] = "ZXY"
    out = out.select([j for j in range(rig.J) if j != k]).dfs_sorted()
    return Variant("fewer_spine", out, truth=truth, notes=f"{rig.names[k]} removed; truth: stiffened original")


def _up_vector(rig: Rig, ctx: Context) -> np.ndarray:
    x = rest_positions(rig.parents, rig.offsets)
    head = ctx.joint(rig, "head")
    top = x[head] if head is not None else x[np.argmax(np.linalg.norm(x - x[0], axis=1))]
    u = top - x[0]
    return u / np.linalg.norm(u)


def v_apose(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    """The arm subtrees (from the upper arm down) get C_j = A^T with A turning the rest upper arm to 45 deg
    below the horizontal (about the shoulder joint): the rest pose becomes an A-pose."""
    up = _up_vector(rig, ctx)
    C = np.broadcast_to(np.eye(3), (rig.J, 3, 3)).copy()
    for s in "lr":
        ua, fa = ctx.need(rig, f"upperarm_{s}"), ctx.need(rig, f"forearm_{s}")
        d = rig.offsets[fa] / np.linalg.norm(rig.offsets[fa])  # rest world direction (rest rotations are I)
        h = d - np.dot(d, up) * up
        h /= np.linalg.norm(h)
        t = np.cos(np.deg2rad(APOSE_DEG)) * h - np.sin(np.deg2rad(APOSE_DEG)) * up
        A = rotation_between(d, t)
        for j in rig.subtree(ua):
            C[j] = A.T
    return Variant("apose", reorient(rig, C), notes=f"rest arms {APOSE_DEG:g} deg below the horizontal")


def v_zup_root(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    out = rig.copy()
    out.rot[:, 0] = M_ZUP @ rig.rot[:, 0]
    out.trans[:, 0] = rig.trans[:, 0] @ M_ZUP.T
    out.offsets[0] = M_ZUP @ rig.offsets[0]
    return Variant("zup_root", out, rotation=M_ZUP, notes="M = +90 deg about X on the root only")


def v_zup_file(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    out = rig.copy()
    out.rot = M_ZUP @ rig.rot @ M_ZUP.T
    out.trans = rig.trans @ M_ZUP.T
    out.offsets = rig.offsets @ M_ZUP.T
    return Variant("zup_file", out, rotation=M_ZUP, notes="whole file Z-up: offsets M o, rotations M R M^T")


def _v_unit(name: str):
    def f(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
        if ctx.unit_m is None:
            raise NotApplicable("the original's unit is unknown (give --unit)")
        s = ctx.unit_m / UNIT_VARIANTS[name]
        out = rig.copy()
        out.trans = rig.trans * s
        out.offsets = rig.offsets * s
        return Variant(name, out, scale=s, unit_m=UNIT_VARIANTS[name], notes=f"x {s:.9g} ({name})")
    f.__doc__ = f"All offsets and translations in {name}."
    return f


def v_six_channels(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    out = rig.copy()
    out.pos_ch = [not e for e in rig.is_end]
    out.order = [o if e else _write_order(o) for o, e in zip(rig.order, rig.is_end)]
    return Variant("six_channels", out, notes="position channels on every joint (= the offsets)")


def _twist_deg(R: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Twist angle [F] (degrees) of rotations R [F, 3, 3] about a unit axis (swing-twist)."""
    w = np.sqrt(np.maximum(0.0, 1.0 + np.trace(R, axis1=-2, axis2=-1))) / 2
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1) / 4
    return np.rad2deg(2 * np.arctan2(v @ axis, np.maximum(w, 1e-12)))


def v_helpers(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
    """IK targets (tracking the feet) and knee poles under the root, a twist bone at mid-forearm (half the
    hand's twist), a prop under the right hand. Original joints unchanged."""
    out = rig.copy()
    gpos, grot = fk_rig(rig)
    rest = rest_positions(rig.parents, rig.offsets)
    size = np.ptp(rest, axis=0).max()
    Gr, xr = grot[:, 0], gpos[:, 0]
    Grt = np.swapaxes(Gr, -1, -2)
    root_order = _write_order(rig.order[0])
    for s, S in (("l", "Left"), ("r", "Right")):
        foot = ctx.need(rig, f"foot_{s}")
        tgt = np.einsum("fab,fb->fa", Grt, gpos[:, foot] - xr)
        trot = Grt @ grot[:, foot]
        t = out.append(f"IK_{S}FootTarget", 0, tgt[0], trot, tgt, True, root_order)
        out.append(f"IK_{S}FootTarget_end", t, [0.0, 0.05 * size, 0.0], is_end=True)
        shin = ctx.need(rig, f"shin_{s}")
        pole = rest[shin] - rest[0] + 0.25 * size * _up_vector(rig, ctx) + 0.1 * size * rng.normal(size=3)
        p = out.append(f"IK_{S}KneePole", 0, pole, None, None, True, root_order)
        out.append(f"IK_{S}KneePole_end", p, [0.0, 0.05 * size, 0.0], is_end=True)
        fa, hand = ctx.need(rig, f"forearm_{s}"), ctx.need(rig, f"hand_{s}")
        o = rig.offsets[hand]
        a = o / np.linalg.norm(o)
        tw = axis_angle(a, 0.5 * _twist_deg(rig.rot[:, hand], a))
        k = out.append(f"{rig.names[fa]}Twist", fa, o / 2, tw, None, False, _write_order(rig.order[fa]))
        out.append(rig.names[fa] + "Twist_end", k, 0.2 * o, is_end=True)
    hand = ctx.need(rig, "hand_r")
    kids = [c for c in rig.children()[hand] if np.linalg.norm(rig.offsets[c]) > 1e-9]
    d = rig.offsets[kids[0]] if kids else rig.offsets[hand] * 0.3
    k = out.append("RightHandProp", hand, 1.5 * d, np.broadcast_to(random_rotation(rng), (rig.F, 3, 3)), None,
                   False, _write_order(rig.order[hand]))
    out.append("RightHandProp_end", k, [0.3 * np.linalg.norm(d), 0.0, 0.0], is_end=True)
    return Variant("helpers", out.dfs_sorted(), notes="IK targets/poles under the root, forearm twist bones, prop")


def _v_rename(scheme: str):
    def f(rig: Rig, ctx: Context, rng: np.random.Generator) -> Variant:
        if not ctx.roles:
            raise NotApplicable("unknown convention: no roles")
        spine = [ctx.roles[rig.names[j]] for j in ctx.spine(rig)]
        out = rig.copy()
        used = set()
        for j in range(rig.J):
            if rig.is_end[j]:
                continue
            role = ctx.roles.get(rig.names[j])
            n = SCHEMES[scheme](role, spine) if role else None
            if n is None or n in used:
                n = f"joint_{j}"
            used.add(n)
            out.names[j] = n
        for j in range(rig.J):
            if rig.is_end[j]:
                out.names[j] = out.names[rig.parents[j]] + "_end"
        return Variant(scheme, out, notes=f"renamed to the {scheme} scheme")
    f.__doc__ = f"Joints renamed to the {scheme} scheme (structure, offsets, channels unchanged)."
    return f


VARIANTS: Dict[str, Callable[[Rig, Context, np.random.Generator], Variant]] = {
    "turned": v_turned, "bones_x": v_bones_x, "split": v_split, "no_fingers": v_no_fingers,
    "fewer_spine": v_fewer_spine, "apose": v_apose, "zup_root": v_zup_root, "zup_file": v_zup_file,
    "millimetres": _v_unit("millimetres"), "inches": _v_unit("inches"), "six_channels": v_six_channels,
    "helpers": v_helpers, "mixamo": _v_rename("mixamo"), "unreal": _v_rename("unreal"),
    "blender": _v_rename("blender"), "daz_names": _v_rename("daz_names"),
}


def make_variant(rig: Rig, ctx: Context, name: str, seed: int = 0, base: str = "") -> Variant:
    rng = np.random.default_rng([seed, zlib.crc32(name.encode()), zlib.crc32(base.encode())])
    v = VARIANTS[name](rig, ctx, rng)
    if v.unit_m is None:
        v.unit_m = ctx.unit_m
    return v


def joint_map(v: Variant, truth: Rig) -> Dict[str, Optional[str]]:
    """Variant joint name (as parsed, End Sites <parent>_end) -> truth joint name or None."""
    tn = truth.end_names()
    return {n: (tn[s] if s is not None else None) for n, s in zip(v.rig.end_names(), v.rig.src)}


def context_for(raw: _bvh.RawBvh, path: str = "", unit_m: Optional[float] = None,
                convention: Optional[str] = None) -> Context:
    conv = convention or detect_convention(raw.skeleton.names)
    return Context(conv, unit_m if unit_m is not None else unit_for_path(path), ROLES.get(conv, {}))


# ---------------------------------------------------------------------------------------------------------
# Checking and the suite


def check_variant_text(text: str, truth_text: str, joints: Dict[str, Optional[str]], rotation, scale: float) -> float:
    """Max |x_variant - s R x_truth| over mapped joints and frames, divided by s times the truth's rest-pose size
    (its largest extent)."""
    a, b = _bvh.parse(text), _bvh.parse(truth_text)
    pa, _ = fk_raw(a)
    pb, _ = fk_raw(b)
    if pa.shape[0] != pb.shape[0]:
        raise AssertionError("frame counts differ")
    ia = {n: i for i, n in enumerate(a.skeleton.names)}
    ib = {n: i for i, n in enumerate(b.skeleton.names)}
    pairs = [(ia[v], ib[t]) for v, t in joints.items() if t is not None]
    if len(pairs) == 0:
        raise AssertionError("no mapped joints")
    xa = pa[:, [p[0] for p in pairs]]
    xb = scale * pb[:, [p[1] for p in pairs]] @ np.asarray(rotation).T
    size = scale * np.ptp(rest_positions(b.skeleton.parents, b.skeleton.offsets), axis=0).max()
    return float(np.max(np.abs(xa - xb)) / size)


def roles_document() -> Dict:
    """ROLES and, per scheme, role -> name (spine names for a three-joint spine; null: a neutral joint_<i>)."""
    roles = sorted(set().union(*[set(t.values()) for t in ROLES.values()]))
    spine3 = ["spine1", "spine2", "spine3"]
    return {"roles": ROLES, "schemes": {s: {r: SCHEMES[s](r, spine3) for r in roles} for s in SCHEMES}}


def unique_stems(paths: Sequence[str]) -> List[str]:
    """Output folder names: the file stem, prefixed with its folder when the stem is only digits (``04`` ->
    ``indian_04``, ``131_01`` -> ``max_friendly_131_01``) or when two files share it."""
    stems = [os.path.splitext(os.path.basename(p))[0] for p in paths]
    out = []
    for p, s in zip(paths, stems):
        if stems.count(s) > 1 or s.replace("_", "").replace("-", "").isdigit():
            parent = os.path.basename(os.path.dirname(os.path.abspath(p)))
            s = f"{parent}_{s}" if parent else s
        out.append(s)
    if len(set(out)) < len(out):  # still ambiguous: number them
        out = [f"{k:02d}_{s}" for k, s in enumerate(out)]
    return out


def make_suite(paths: Sequence[str], out_dir: str, frames: Optional[int] = None, seed: int = 0,
               units: Optional[Sequence[Optional[float]]] = None, variants: Optional[Sequence[str]] = None,
               check: bool = True, log=print) -> List[Dict]:
    """Writes DIR/<stem>/{original,<variant>[,_truth]}.bvh and DIR/manifest.json (see module doc)."""
    names = list(variants or VARIANTS)
    manifest: List[Dict] = []
    stems = unique_stems(paths)
    for i, (path, stem) in enumerate(zip(paths, stems)):
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            raw = _bvh.parse(fh.read())
        unit = units[i] if units and i < len(units) else None
        ctx = context_for(raw, path, unit)
        rig = rig_from_raw(raw, frames)
        base_dir = os.path.join(out_dir, stem)
        os.makedirs(base_dir, exist_ok=True)
        orig_text = raw_text(raw, frames)
        with open(os.path.join(base_dir, "original.bvh"), "w") as fh:
            fh.write(orig_text)
        log(f"{stem}: {path} convention={ctx.convention} unit={ctx.unit_m} frames={rig.F} joints={rig.J}")
        for name in names:
            try:
                v = make_variant(rig, ctx, name, seed, stem)
            except NotApplicable as e:
                log(f"  {name}: skipped ({e})")
                continue
            text = rig_text(v.rig)
            rel = f"{stem}/{name}.bvh"
            with open(os.path.join(out_dir, rel), "w") as fh:
                fh.write(text)
            truth, truth_text, truth_rel = rig, orig_text, f"{stem}/original.bvh"
            if v.truth is not None:
                truth, truth_text, truth_rel = v.truth, rig_text(v.truth), f"{stem}/{name}_truth.bvh"
                with open(os.path.join(out_dir, truth_rel), "w") as fh:
                    fh.write(truth_text)
            joints = joint_map(v, truth)
            entry = {"base": stem, "convention": ctx.convention, "source": path, "variant": name, "file": rel,
                     "truth": truth_rel, "world": {"rotation": np.asarray(v.rotation).tolist(), "scale": v.scale},
                     "unit_m": v.unit_m, "frames": rig.F, "notes": v.notes, "joints": joints}
            if check:
                err = check_variant_text(text, truth_text, joints, v.rotation, v.scale)
                entry["max_error_rel"] = err
                if err > 1e-6:
                    raise AssertionError(f"{stem}/{name}: FK deviates by {err:.3g} of the body size")
                log(f"  {name}: ok (max deviation {err:.2g} of the body size)")
            manifest.append(entry)
    with open(os.path.join(out_dir, "manifest.json"), "w") as fh:
        json.dump(manifest, fh, indent=1)
    with open(os.path.join(out_dir, "roles.json"), "w") as fh:
        json.dump(roles_document(), fh, indent=1)
    return manifest
