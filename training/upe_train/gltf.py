"""Plain-Python .glb reader for rigged characters: node tree, skin joints, inverse
bind matrices -> the skin's BIND pose as a BVH-like skeleton (upe_train.bvh).

Why not the nodes' own TRS: several staged characters (Quaternius_Wizard,
Stamenov_girl) store a node rest pose that is not the pose their mesh was bound
in; the bind pose (what the mesh looks like undeformed) is the inverse of each
joint's inverse bind matrix.

Rules (the joint order and parents are tests/gltf_skeleton.hpp's):
* Joints: the skin's joints in depth-first order of the node tree (scene roots
  and children in file order); a joint's parent is its nearest ancestor that is a
  skin joint (-1 if none).
* Bind world matrix of joint j: W_j = M IBM_j^-1, where M is the world matrix (at
  the nodes' rest) of the non-joint ancestors of the first root joint (CesiumMan:
  its Z-up -> Y-up matrix; Blender files: the armature node). glTF renders a
  bound vertex with G_j IBM_j, so at the bind pose G_j = M IBM_j^-1 when the mesh
  space is the armature's, which holds for every staged character (checked by
  ``bind_vs_rest``: the joints whose node rest is their bind pose agree to 1e-4).
* Uniform scale is baked into positions (upe's FK is rigid); units are the
  file's (glTF: metres).
* The skeleton is returned in the identity-rest form the BVH modules use: rest
  rotations identity, offsets o_j = bind world position_j - position_parent, so the
  rest pose IS the bind pose. A glTF node's local rotation follows from a module's
  (world-aligned) local rotation R'_j as  q_node_j = B_p^T R'_j B_j  with B the
  bind world rotations (``bind_rotations``; MODULE_CONTRACT.md section 3.1).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import List

import numpy as np

from . import bvh
from .rotations import quat_to_matrix

COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


@dataclass
class Glb:
    json: dict
    bin: bytes

    @property
    def nodes(self) -> List[dict]:
        return self.json["nodes"]


def read_glb(path: str) -> Glb:
    """The JSON chunk and the (first) binary chunk of a .glb (glTF 2.0 binary)."""
    with open(path, "rb") as fh:
        b = fh.read()
    magic, version, _ = struct.unpack("<III", b[:12])
    if magic != 0x46546C67 or version != 2:
        raise ValueError(f"{path}: not a glTF 2.0 binary")
    off, js, binary = 12, None, b""
    while off < len(b):
        n, kind = struct.unpack("<II", b[off:off + 8])
        chunk = b[off + 8:off + 8 + n]
        if kind == 0x4E4F534A:
            js = json.loads(chunk)
        elif kind == 0x004E4942 and not binary:
            binary = chunk
        off += 8 + n
    return Glb(js, binary)


def accessor(g: Glb, i: int) -> np.ndarray:
    """Accessor i as float64 [count, width] (plain buffer views of buffer 0)."""
    a = g.json["accessors"][i]
    v = g.json["bufferViews"][a["bufferView"]]
    dt = np.dtype(COMPONENT[a["componentType"]])
    w = WIDTH[a["type"]]
    start = v.get("byteOffset", 0) + a.get("byteOffset", 0)
    stride = v.get("byteStride", w * dt.itemsize)
    raw = np.frombuffer(g.bin, np.uint8, count=stride * (a["count"] - 1) + w * dt.itemsize, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (a["count"], w * dt.itemsize), (stride, 1))
    return np.ascontiguousarray(rows).view(dt).reshape(a["count"], w).astype(np.float64)


def node_local(n: dict) -> np.ndarray:
    """4x4 local matrix of a node (matrix, or T R S)."""
    if "matrix" in n:
        return np.array(n["matrix"], np.float64).reshape(4, 4).T  # column-major in the file
    m = np.eye(4)
    x, y, z, w = n.get("rotation", [0, 0, 0, 1])
    m[:3, :3] = quat_to_matrix(np.array([w, x, y, z])) * np.array(n.get("scale", [1, 1, 1]))[None]
    m[:3, 3] = n.get("translation", [0, 0, 0])
    return m


def node_parents(g: Glb) -> List[int]:
    par = [-1] * len(g.nodes)
    for i, n in enumerate(g.nodes):
        for c in n.get("children", []):
            par[c] = i
    return par


def world_matrices(g: Glb) -> np.ndarray:
    par = node_parents(g)
    W = [None] * len(g.nodes)

    def get(i):
        if W[i] is None:
            W[i] = node_local(g.nodes[i]) if par[i] < 0 else get(par[i]) @ node_local(g.nodes[i])
        return W[i]

    return np.stack([get(i) for i in range(len(g.nodes))])


@dataclass
class SkinSkeleton:
    names: List[str]
    parents: List[int]
    nodes: List[int]  # joint -> glTF node
    bind: np.ndarray  # [J, 4, 4] bind world matrices (scale included)
    rest: np.ndarray  # [J, 4, 4] node-rest world matrices

    @property
    def positions(self) -> np.ndarray:
        return self.bind[:, :3, 3].copy()

    def bind_rotations(self) -> np.ndarray:
        """[J, 3, 3] bind world rotations (scale divided out)."""
        R = self.bind[:, :3, :3]
        return R / np.linalg.norm(R, axis=1, keepdims=True)

    def bind_vs_rest(self) -> np.ndarray:
        """Per joint |bind position - node-rest position| (file units)."""
        return np.linalg.norm(self.bind[:, :3, 3] - self.rest[:, :3, 3], axis=1)


def skin_skeleton(g: Glb, skin: int = 0) -> SkinSkeleton:
    s = g.json["skins"][skin]
    joints = list(s["joints"])
    isj = set(joints)
    par = node_parents(g)
    order: List[int] = []
    stack = [i for i in reversed(range(len(g.nodes))) if par[i] < 0]
    while stack:
        n = stack.pop()
        if n in isj:
            order.append(n)
        stack += list(reversed(g.nodes[n].get("children", [])))
    if len(order) != len(joints):
        raise ValueError(f"skin {skin}: {len(joints)} joints, {len(order)} reached in the node tree")
    W = world_matrices(g)
    ibm = accessor(g, s["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1) if "inverseBindMatrices" in s \
        else np.tile(np.eye(4), (len(joints), 1, 1))
    a = par[order[0]]
    while a >= 0 and a in isj:
        a = par[a]
    M = W[a] if a >= 0 else np.eye(4)
    bind = np.stack([M @ np.linalg.inv(ibm[joints.index(n)]) for n in order])
    upe_parent = []
    for n in order:
        a = par[n]
        while a >= 0 and a not in isj:
            a = par[a]
        upe_parent.append(order.index(a) if a >= 0 else -1)
    names = []
    for n in order:
        nm = g.nodes[n].get("name") or f"node_{n}"
        names.append(nm if nm not in names else f"{nm}#{n}")
    return SkinSkeleton(names, upe_parent, order, bind, W[order])


def as_bvh_skeleton(sk: SkinSkeleton, keep: List[str] = None) -> bvh.Skeleton:
    """The bind pose in identity-rest form (offsets = bind world offsets). ``keep``
    restricts to a subset of joints (IK-helper bones dropped); parents are then the
    nearest kept ancestors. No End Sites (glTF joints are all real nodes)."""
    idx = [i for i, n in enumerate(sk.names) if keep is None or n in keep]
    p = sk.positions
    parents, offs = [], []
    for i in idx:
        a = sk.parents[i]
        while a >= 0 and a not in idx:
            a = sk.parents[a]
        parents.append(idx.index(a) if a >= 0 else -1)
        offs.append(p[i] - (p[a] if a >= 0 else 0))
    return bvh.Skeleton([sk.names[i] for i in idx], parents, np.array(offs), np.zeros(len(idx), bool))
