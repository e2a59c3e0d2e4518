"""The humanoid glTF characters as module skeletons, and their training motion.

Why: the characters have no usable motion of their own (a few canned loops), so
their modules train on the training mocap transferred onto them (``transfer``),
and are evaluated on the held-out mocap transferred the same way.

Skeleton (``skeleton``): the skin's bind pose (upe_train.gltf: inverse bind
matrices, not the node rest -- Wizard and girl differ), identity-rest form, joints
in the skin's depth-first order, with per character:
* ``drop``: IK helper bones that are not part of the body (ground ``Bone`` /
  ``Root``, pole targets, IK leg targets, the Wizard's weapon socket);
* ``reparent``: the Quaternius rigs' feet are IK targets hanging from the ground
  bone; they sit at the shin's tip, so they become children of the shin;
* ``toe``: a leaf ``<Foot>_end`` (an End Site) at the foot joint + L * the foot bone's
  axis (Blender bones point along their local +Y; checked: forward, +Z),
  L = 0.08 x the character's height (ankle to ball of foot of an adult ~ 0.08 H), for
  rigs without a toe joint.
The joint correspondence to the anchor is anchor.GLTF_CONVENTIONS (by name).

Motion (``transfer``), documented joint "limits": nothing is sampled freely. Each
frame of a source take (any BVH convention with an anchor.CONVENTIONS entry) is
copied onto the character bone by bone, so every pose is a captured human pose
and the joint ranges are the captured ones. Driven character joints: root, the
spine chain (each joint takes the source spine joint at the same arc-length
fraction of root -> neck), neck, head, and per side hip, knee, ankle, clavicle,
shoulder, elbow, wrist. A driven joint's world rotation is
  G_c(t) = G_s(t) A,   A = min_rotation(d_c, d_s)
with d_c / d_s the bind / rest direction from the joint to the next driven joint
(character / source; A = I for root, head and chain ends), so every driven bone
points where the source bone points (T-pose mocap onto A-pose characters
included) and twists with it. ``follow`` joints copy a sibling's world rotation
(the Robot's three palms move with the wrist); every other joint (fingers, toes)
keeps its bind pose relative to its parent. The root moves along the source root
path scaled by the ratio of root heights.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Dict, List

import numpy as np

from . import anchor, bvh, conventions, gltf
from .rotations import min_rotation

GLTF_DIR = "gltf_characters"
TOE_FRACTION = 0.08


@dataclass(frozen=True)
class Character:
    name: str
    drop: tuple = ()
    reparent: Dict[str, str] = field(default_factory=dict)
    toe: tuple = ()  # feet that get a "<foot>_end" tip
    follow: Dict[str, str] = field(default_factory=dict)


CHARACTERS: Dict[str, Character] = {c.name: c for c in (
    Character("CesiumMan"),
    Character("RiggedFigure"),
    Character("Quaternius_Robot", drop=("Bone", "PoleTarget.L", "PoleTarget.R"),
              reparent={"Foot.L": "LowerLeg.L", "Foot.R": "LowerLeg.R"}, toe=("Foot.L", "Foot.R"),
              follow={"Palm1.L": "Palm2.L", "Palm3.L": "Palm2.L", "Palm1.R": "Palm2.R", "Palm3.R": "Palm2.R"}),
    Character("Quaternius_Wizard", drop=("Root", "PoleTarget.L", "PoleTarget.R", "Weapon.R"),
              reparent={"Foot.L": "LowerLeg.L", "Foot.R": "LowerLeg.R"}, toe=("Foot.L", "Foot.R"),
              follow={"Thumb1.L": "Fist.L", "Thumb1.R": "Fist.R"}),
    Character("Stamenov_girl", drop=("IKLegPole.L", "IKLegTarget.L", "IKLegPole.R", "IKLegTarget.R"),
              toe=("Foot.L", "Foot.R")),
)}


def glb_path(name: str, root: str) -> str:
    return os.path.join(root, GLTF_DIR, name + ".glb")


def skeleton(name: str, root: str):
    """(bvh.Skeleton in identity-rest form = the bind pose, glTF node name per joint
    ("" for a synthesised toe), bind world rotations [J, 3, 3] of those nodes)."""
    spec = CHARACTERS[name]
    sk = gltf.skin_skeleton(gltf.read_glb(glb_path(name, root)))
    P, B = sk.positions, sk.bind_rotations()
    keep = [i for i, n in enumerate(sk.names) if n not in spec.drop]
    par = {}
    for i in keep:
        a = sk.parents[i]
        while a >= 0 and a not in keep:
            a = sk.parents[a]
        if sk.names[i] in spec.reparent:
            a = sk.names.index(spec.reparent[sk.names[i]])
        par[i] = a
    roots = [i for i in keep if par[i] < 0]
    if len(roots) != 1:
        raise ValueError(f"{name}: {len(roots)} roots after dropping helpers ({[sk.names[i] for i in roots]})")
    height = float(P[keep, 1].max() - P[keep, 1].min())
    # depth-first order over the kept tree (children in skin order), toes after their foot
    order: List[int] = []
    stack = roots[:]
    while stack:
        j = stack.pop()
        order.append(j)
        if sk.names[j] in spec.toe:
            order.append(-1 - j)  # the synthesised tip of foot j
        stack += [c for c in reversed(keep) if par[c] == j]
    names, parents, pos, rots, nodes = [], [], [], [], []
    for j in order:
        if j >= 0:
            names.append(sk.names[j]), nodes.append(sk.names[j]), pos.append(P[j]), rots.append(B[j])
            parents.append(-1 if par[j] < 0 else names.index(sk.names[par[j]]))
        else:
            f = -1 - j
            names.append(sk.names[f] + "_end"), nodes.append(""), rots.append(B[f])
            pos.append(P[f] + TOE_FRACTION * height * B[f][:, 1])
            parents.append(names.index(sk.names[f]))
    pos = np.array(pos)
    offs = np.array([pos[i] - (pos[p] if p >= 0 else 0) for i, p in enumerate(parents)])
    ends = np.array([n.endswith("_end") for n in names])
    return bvh.Skeleton(names, parents, offs, ends), nodes, np.array(rots)


def module_values(name: str, root: str) -> Dict[str, str]:
    """KVAL entries of a character's module (MODULE_CONTRACT.md section 3.1): how the
    SKEL joints relate to the glTF file's nodes."""
    import json

    from .rotations import matrix_to_quat

    sk, nodes, B = skeleton(name, root)
    q = matrix_to_quat(B)
    return {"gltf.file": f"{GLTF_DIR}/{name}.glb", "gltf.rest": "bind",
            "gltf.nodes": json.dumps(nodes),
            "gltf.bind_rotations": json.dumps([[round(float(x), 7) for x in r] for r in q]),
            "gltf.rule": "SKEL = the skin's bind pose (inverse bind matrices) with identity rest rotations; "
                         "node local rotation = B_parent^T R_j B_j (B = gltf.bind_rotations, wxyz, world; "
                         "\"\" nodes are synthesised toe tips); helpers dropped / feet re-parented: "
                         "training/upe_train/characters.py"}


def _chain(parents: List[int], top: int, bottom: int) -> List[int]:
    c = [top]
    while c[-1] != bottom:
        c.append(parents[c[-1]])
        if c[-1] < 0:
            raise ValueError("not a chain")
    return c[::-1]  # bottom (root) ... top (neck)


def _arc(P: np.ndarray, chain: List[int]) -> np.ndarray:
    seg = np.linalg.norm(np.diff(P[chain], axis=0), axis=1)
    c = np.concatenate([[0], np.cumsum(seg)])
    return c / max(c[-1], 1e-12)


def drivers(char: bvh.Skeleton, src: bvh.Skeleton):
    """{character joint: (source joint, character aim joint or -1, source aim joint)}."""
    cc, sc = anchor.identify(char.names), anchor.identify(src.names)
    Pc = conventions.rest_positions(char.parents, char.offsets)
    Ps = conventions.rest_positions(src.parents, src.offsets)
    out: Dict[int, tuple] = {}
    ci, si = char.names.index, src.names.index
    C, S = anchor.CONVENTIONS[cc], anchor.CONVENTIONS[sc]
    chain_c = _chain(char.parents, ci(C["neck"]), ci(C["root"]))
    chain_s = _chain(src.parents, si(S["neck"]), si(S["root"]))
    fc, fs = _arc(Pc, chain_c), _arc(Ps, chain_s)
    for k, j in enumerate(chain_c[:-1]):  # root and spine: the source segment at the same arc fraction
        m = int(np.clip(np.searchsorted(fs, fc[k], side="right") - 1, 0, len(chain_s) - 2))
        out[j] = (chain_s[m], chain_c[k + 1] if k > 0 else -1, chain_s[m + 1])
    out[chain_c[-1]] = (si(S["neck"]), ci(C["head"]), si(S["head"]))
    out[ci(C["head"])] = (si(S["head"]), -1, -1)
    for side in ("left", "right"):
        mc, ms = anchor._side_map(cc, side), anchor._side_map(sc, side)
        keys = ["clavicle", "shoulder", "elbow", "wrist", "hand_tip", None, "hip", "knee", "ankle", "foot"]
        for a, b in zip(keys[:-1], keys[1:]):
            if a is None or a in ("hand_tip", "foot") or mc[a] is None or ms[a] is None:
                continue
            j = ci(mc[a])
            if j in out:  # a chest standing in for the clavicle is driven by the spine
                continue
            aim = b is not None and mc.get(b) is not None and ms.get(b) is not None
            out[j] = (si(ms[a]), ci(mc[b]) if aim else -1, si(ms[b]) if aim else -1)
    return out


def transfer(src: bvh.Motion, char: bvh.Skeleton, spec: Character) -> bvh.Motion:
    """The source take on the character (module doc): local rotations [F, J, 3, 3]."""
    drv = drivers(char, src.skeleton)
    Pc = conventions.rest_positions(char.parents, char.offsets)
    Ps = conventions.rest_positions(src.skeleton.parents, src.skeleton.offsets)
    _, Gs = bvh.fk(src)
    F, J = src.frame_count, char.joint_count
    G = np.zeros((F, J, 3, 3))
    for j in range(J):
        p = char.parents[j]
        if j in drv:
            s, ca, sa = drv[j]
            A = np.eye(3)
            if ca >= 0:  # a zero-length bone (BVH skeletons have some) has no direction to align
                dc, ds = Pc[ca] - Pc[j], Ps[sa] - Ps[s]
                if min(np.linalg.norm(dc), np.linalg.norm(ds)) > 1e-6:
                    A = min_rotation(dc, ds)
            G[:, j] = Gs[:, s] @ A
        elif char.names[j] in spec.follow:
            G[:, j] = G[:, char.names.index(spec.follow[char.names[j]])]
        else:
            G[:, j] = G[:, p] if p >= 0 else np.eye(3)
    R = G.copy()
    for j in range(1, J):
        R[:, j] = np.swapaxes(G[:, char.parents[j]], -1, -2) @ G[:, j]
    hc = Pc[0, 1] - Pc[:, 1].min()
    hs = Ps[0, 1] - Ps[:, 1].min()
    root = src.root * (hc / hs)
    return bvh.Motion(char, R, root, src.fps, src.source_path)


if __name__ == "__main__":  # prints each character's module skeleton
    from . import dataset

    for n in CHARACTERS:
        sk, nodes, _ = skeleton(n, dataset.DATA_ROOT)
        P = conventions.rest_positions(sk.parents, sk.offsets)
        print(f"{n}: {sk.joint_count} joints, height {P[:, 1].max() - P[:, 1].min():.3f}")
        for i, nm in enumerate(sk.names):
            print(f"  {i:2d} {nm:28s} parent {sk.parents[i]:2d} {np.round(P[i], 3)}")
