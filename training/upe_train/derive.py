"""Derived skeletons: a shipped convention's takes re-expressed on a different
skeleton with the SAME world joint positions, so a retarget from the base
skeleton to the derived one has an exact ground truth (upe_train.retarget).

Why: the data hold no two skeletons performing the same motion, so the
cross-skeleton metric of issue 3 is built the way the cross-structural Mixamo
protocol builds its pairs: change the skeleton, keep the motion.

All three operate on a ``bvh.Motion`` (local rotations R_j, rest offsets o_j,
rest rotations identity; FK: G_j = G_p R_j, p_j = p_p + G_p o_j) and return
``(base, derived)``, two Motions whose shared joints have identical world positions
every frame (test_derive checks it to 1e-5 m):

* ``split`` -- bones split in two: for a bone p -> j a joint ``<j>_mid`` is
  inserted at the midpoint (parent p, offset o_j / 2, rotation identity) and j
  hangs from it with offset o_j / 2 and its own rotation. The original joints do
  not move; the inserted joints sit exactly at the bone midpoints.
* ``apose`` -- rest pose changed to an A-pose with re-oriented bone axes: every
  joint's frame is rotated by a constant C_j (G'_j = G_j C_j), so
  R'_j = C_p^T R_j C_j and o'_j = C_p^T o_j (positions unchanged). C_j^T = A_j T_j:
  A_j turns the arm subtrees (from the upper-arm joint down) 45 deg down about +Z,
  which makes the rest pose an A-pose, and T_j is a twist (+60 deg on the left and
  centre, -30 deg on the right, _twist_deg) about the joint's single child's rest
  direction, which leaves the rest offsets alone but re-orients every local frame
  (as a rig whose bone axes follow the bones does). Joints with several children or
  a zero-length child get no twist; End Sites take their parent's C (so their local
  rotation stays identity).
* ``remove`` -- joints removed. A leaf chain (toes, an eye, a finger: the joint and
  its unbranched descendants) is simply dropped. An interior
  joint k (a spine joint) cannot be dropped from a rigid skeleton while its
  children keep their positions (the bone p -> child would change length as R_k
  moves), so the BASE motion is first re-expressed with k held straight
  (R_k := I, children R_c := R_k R_c: every global rotation is kept and the
  subtree of k only translates by G_p (o_c - R_k o_c): up to 2.3 cm on the m21
  walk for Spine), and the
  derived skeleton drops k (children: parent p, offset o_k + o_c, rotation R_k R_c).
  The pair (stiffened base, derived) is exact; the source side of the retarget
  metric is the stiffened take, which is still a plain motion of the base skeleton.

DERIVED names the derivations the metric uses, on two bases: m21 (its module is the
best trained one, 0.79 cm IK; one 64-frame test take) and daz (2530 test frames; the
removal drops the abdomen, the eyes and all ten finger chains, 57 -> 22 joints).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Sequence, Tuple

import numpy as np

from . import bvh


@dataclass(frozen=True)
class Derivation:
    name: str  # the derived skeleton's convention name (module skeleton_name)
    base: str  # base convention (anchor.CONVENTIONS key)
    kind: str  # split | apose | remove
    joints: Tuple[str, ...]  # split: the bones' child joints; apose: upper-arm joints (left, right); remove: joints


DERIVED: Dict[str, Derivation] = {d.name: d for d in (
    Derivation("m21_split", "m21", "split",
               ("Spine1", "LeftLeg", "RightLeg", "LeftForeArm", "RightForeArm", "LeftFoot", "RightFoot")),
    Derivation("m21_apose", "m21", "apose", ("LeftArm", "RightArm")),
    Derivation("m21_remove", "m21", "remove", ("Spine", "LeftToeBase", "RightToeBase")),
    Derivation("daz_split", "daz", "split", ("chest", "lShin", "rShin", "lForeArm", "rForeArm", "lFoot", "rFoot")),
    Derivation("daz_apose", "daz", "apose", ("lShldr", "rShldr")),
    Derivation("daz_remove", "daz", "remove", ("abdomen", "leftEye", "rightEye") + tuple(
        f"{s}{f}1" for s in "lr" for f in ("Thumb", "Index", "Mid", "Ring", "Pinky"))),
)}

APOSE_DEG = 45.0


def _children(parents: Sequence[int]) -> List[List[int]]:
    ch: List[List[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            ch[p].append(j)
    return ch


def _subtree(parents: Sequence[int], j: int) -> List[int]:
    out, ch = [j], _children(parents)
    i = 0
    while i < len(out):
        out += ch[out[i]]
        i += 1
    return out


def split_bones(m: bvh.Motion, children: Sequence[str]) -> bvh.Motion:
    """Inserts ``<j>_mid`` halfway along the bone parent(j) -> j for each named j."""
    sk = m.skeleton
    cut = {sk.index(n) for n in children}
    names, parents, offs, ends, src = [], [], [], [], []  # src: old index or -1 - j for an inserted joint
    new_of: Dict[int, int] = {}
    for j in range(sk.joint_count):
        p = new_of[sk.parents[j]] if sk.parents[j] >= 0 else -1
        o = sk.offsets[j]
        if j in cut:
            names.append(sk.names[j] + "_mid"), parents.append(p), offs.append(o / 2), ends.append(False)
            src.append(-1)
            p, o = len(names) - 1, o / 2
        new_of[j] = len(names)
        names.append(sk.names[j]), parents.append(p), offs.append(o), ends.append(bool(sk.is_end_site[j]))
        src.append(j)
    F = m.frame_count
    rot = np.broadcast_to(np.eye(3), (F, len(names), 3, 3)).copy()
    for k, s in enumerate(src):
        if s >= 0:
            rot[:, k] = m.rotations[:, s]
    out = bvh.Skeleton(names, parents, np.array(offs, np.float64), np.array(ends, bool))
    return bvh.Motion(out, rot, m.root.copy(), m.fps, m.source_path)


def _twist_deg(name: str) -> float:
    """Deterministic twist per joint: +60 deg on the left / centre, -30 deg on the right,
    so the two sides are not mirror images of each other either."""
    return -30.0 if name.startswith(("Right", "right", "r")) and not name.startswith("root") else 60.0


def _axis_angle(axis: np.ndarray, deg: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = np.deg2rad(deg)
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def apose_frames(sk: bvh.Skeleton, upper_arms: Sequence[str], deg: float = APOSE_DEG) -> np.ndarray:
    """C_j [J, 3, 3] of the ``apose`` derivation (module doc)."""
    J = sk.joint_count
    ch = _children(sk.parents)
    A = np.broadcast_to(np.eye(3), (J, 3, 3)).copy()
    for n in upper_arms:
        a = sk.index(n)
        side = np.sign(sk.offsets[ch[a][0]][0]) if ch[a] else 1.0  # +1: the arm points along +X (left)
        Az = _axis_angle(np.array([0, 0, 1.0]), -side * deg)  # turns +X (left) / -X (right) downwards
        for j in _subtree(sk.parents, a):
            A[j] = Az
    Ct = np.broadcast_to(np.eye(3), (J, 3, 3)).copy()  # C_j^T
    for j in range(J):
        T = np.eye(3)
        if len(ch[j]) == 1 and np.linalg.norm(sk.offsets[ch[j][0]]) > 1e-6 and not sk.is_end_site[j]:
            T = _axis_angle(sk.offsets[ch[j][0]], _twist_deg(sk.names[j]))
        Ct[j] = A[j] @ T
    for j in range(J):
        if sk.is_end_site[j]:
            Ct[j] = Ct[sk.parents[j]]
    return np.swapaxes(Ct, -1, -2)


def reorient(m: bvh.Motion, C: np.ndarray) -> bvh.Motion:
    """G'_j = G_j C_j: R'_j = C_p^T R_j C_j (root: R_0 C_0), o'_j = C_p^T o_j."""
    sk = m.skeleton
    P = np.array(sk.parents)
    Cp = np.where((P >= 0)[:, None, None], C[np.maximum(P, 0)], np.eye(3))
    rot = np.swapaxes(Cp, -1, -2)[None] @ m.rotations @ C[None]
    off = np.einsum("jba,jb->ja", Cp, sk.offsets)  # C_p^T o_j
    off[0] = sk.offsets[0]
    out = bvh.Skeleton(list(sk.names), list(sk.parents), off, sk.is_end_site.copy())
    return bvh.Motion(out, rot, m.root.copy(), m.fps, m.source_path)


def stiffen(m: bvh.Motion, joints: Sequence[int]) -> bvh.Motion:
    """R_k := I with the children's global rotations kept (R_c := R_k R_c)."""
    rot = m.rotations.copy()
    ch = _children(m.skeleton.parents)
    for k in joints:
        for c in ch[k]:
            rot[:, c] = rot[:, k] @ rot[:, c]
        rot[:, k] = np.eye(3)
    return bvh.Motion(m.skeleton, rot, m.root.copy(), m.fps, m.source_path)


def remove_joints(m: bvh.Motion, names: Sequence[str]) -> Tuple[bvh.Motion, bvh.Motion]:
    """(stiffened base, derived without the joints); a removed leaf takes its subtree."""
    sk = m.skeleton
    ch = _children(sk.parents)
    drop, interior = set(), []
    for n in names:
        k = sk.index(n)
        sub = _subtree(sk.parents, k)
        if all(len(ch[c]) <= 1 for c in sub):  # a leaf chain (toes, a finger, an eye): drop it whole
            drop.update(sub)
        else:
            drop.add(k)
            interior.append(k)
    base = stiffen(m, interior) if interior else m
    keep = [j for j in range(sk.joint_count) if j not in drop]
    new_of = {j: i for i, j in enumerate(keep)}
    parents, offs = [], []
    for j in keep:
        p, o = sk.parents[j], sk.offsets[j].copy()
        while p >= 0 and p in drop:  # only interior (stiffened) joints are skipped here
            o = o + sk.offsets[p]
            p = sk.parents[p]
        parents.append(new_of[p] if p >= 0 else -1)
        offs.append(o)
    out = bvh.Skeleton([sk.names[j] for j in keep], parents, np.array(offs), sk.is_end_site[keep].copy())
    return base, bvh.Motion(out, base.rotations[:, keep].copy(), base.root.copy(), m.fps, m.source_path)


def derive(m: bvh.Motion, name: str) -> Tuple[bvh.Motion, bvh.Motion]:
    """(base, derived) Motions of the derivation ``name`` (DERIVED)."""
    d = DERIVED[name]
    if d.kind == "split":
        return m, split_bones(m, d.joints)
    if d.kind == "apose":
        return m, reorient(m, apose_frames(m.skeleton, d.joints))
    if d.kind == "remove":
        return remove_joints(m, d.joints)
    raise ValueError(d.kind)


def shared_joints(base: bvh.Skeleton, derived: bvh.Skeleton) -> Tuple[np.ndarray, np.ndarray]:
    """Index pairs (base, derived) of the joints both skeletons have (by name)."""
    bi = {n: i for i, n in enumerate(base.names)}
    pairs = [(bi[n], i) for i, n in enumerate(derived.names) if n in bi]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])

