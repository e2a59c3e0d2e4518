"""Up axis, facing and unit inference on a rest skeleton: a line-by-line port of
``upe::convention`` in include/upe/motion.hpp, so Python and C++ read every file
into the same metres / Y-up / +Z-facing frame.

Rules (copied from motion.hpp; change both or neither):
* Up: from the root follow single-child links to the first joint with >= 2
  children (the pelvis). Its largest child subtree is the upper body; up is the
  signed file axis closest to centroid(upper) - centroid(other pelvis subtrees).
* Facing: mirror-named pairs (left/right anywhere, first letter l/r, or a
  ``_l``/``.l``/``-l``/`` l`` suffix) give left = sum(left - right) projected on
  the horizontal plane, snapped to an axis; forward = left x up. Without pairs,
  the toes (the two lowest leaves) give forward; without either, +Z (Y-up files).
* Units: height = rest extent along up (end sites included), pelvis = height of
  the branching joint above the lowest point; the first of metres, cm, mm,
  inches, CMU units (0.0254/0.45 m) with height in [1.25, 2.25] m and pelvis in
  [0.65, 1.15] m wins; otherwise the skeleton is scaled to a 1.7 m height
  ("normalised", this is what happens to the ~4 cm FAIR units).
* The axis change M is a proper rotation (signed permutation, det +1): offsets
  and translations become scale * M v, rotations M R M^T.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

AXES = {"+X": (1, 0, 0), "-X": (-1, 0, 0), "+Y": (0, 1, 0), "-Y": (0, -1, 0), "+Z": (0, 0, 1), "-Z": (0, 0, -1)}
UNITS = [(1.0, "metres"), (0.01, "centimetres"), (0.001, "millimetres"), (0.0254, "inches"), (0.0254 / 0.45, "cmu_units")]


@dataclass
class Resolved:
    scale: float  # metres per file unit
    unit_name: str
    source_up: str
    source_forward: str
    m: np.ndarray  # 3x3, target = m @ source
    source_height: float  # file units


def axis_vector(a: str) -> np.ndarray:
    return np.array(AXES[a], dtype=np.float64)


def snap_to_axis(v: np.ndarray) -> Optional[str]:
    """Closest signed axis (ties x, then y, then z); None for ~0."""
    ax, ay, az = np.abs(v)
    if not ax + ay + az > 1e-12:
        return None
    if ax >= ay and ax >= az:
        return "+X" if v[0] > 0 else "-X"
    if ay >= az:
        return "+Y" if v[1] > 0 else "-Y"
    return "+Z" if v[2] > 0 else "-Z"


def rest_positions(parents: Sequence[int], offsets: np.ndarray) -> np.ndarray:
    p = np.zeros((len(parents), 3))
    for j, par in enumerate(parents):
        p[j] = offsets[j] + (p[par] if par >= 0 else 0.0)
    return p


def find_pelvis(parents: Sequence[int]) -> int:
    n = len(parents)
    children = [[] for _ in range(n)]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    j = 0
    while True:
        if len(children[j]) >= 2:
            return j
        if not children[j]:
            return -1
        j = children[j][0]


def infer_up(parents: Sequence[int], pos: np.ndarray) -> str:
    pelvis = find_pelvis(parents)
    if pelvis < 0:
        return "+Y"
    n = len(parents)
    top = [-1] * n
    size = [0] * n
    for j in range(pelvis + 1, n):
        p = parents[j]
        if p == pelvis:
            top[j] = j
        elif p >= 0:
            top[j] = top[p]
        if top[j] >= 0:
            size[top[j]] += 1
    upper = -1
    for j in range(n):
        if top[j] == j and (upper < 0 or size[j] > size[upper]):
            upper = j
    up_idx = [j for j in range(n) if top[j] >= 0 and top[j] == upper]
    other = [j for j in range(n) if top[j] >= 0 and top[j] != upper]
    if not up_idx or not other:
        return "+Y"
    a = snap_to_axis(pos[up_idx].mean(0) - pos[other].mean(0))
    return a or "+Y"


def mirror_candidates(name: str):
    """[(mirror_name, side)] for the three naming rules; side +1 = left."""
    out = []
    lower = name.lower()
    l, r = lower.find("left"), lower.find("right")
    if l >= 0 or r >= 0:
        is_left = l >= 0 and (r < 0 or l < r)
        at = l if is_left else r
        frm = name[at : at + (4 if is_left else 5)]
        repl = "right" if is_left else "left"
        upper_first = frm[0].isupper() and "A" <= frm[0] <= "Z"
        upper_all = upper_first and len(frm) > 1 and "A" <= frm[1] <= "Z"
        repl = "".join(c.upper() if (upper_all or (i == 0 and upper_first)) else c for i, c in enumerate(repl))
        out.append((name[:at] + repl + name[at + len(frm) :], 1 if is_left else -1))
    if len(name) > 1:
        m = {"l": "r", "L": "R", "r": "l", "R": "L"}.get(name[0])
        if m:
            out.append((m + name[1:], 1 if name[0] in "lL" else -1))
    if len(name) > 2 and name[-2] in "_.- ":
        m = {"l": "r", "L": "R", "r": "l", "R": "L"}.get(name[-1])
        if m:
            out.append((name[:-1] + m, 1 if name[-1] in "lL" else -1))
    return out


def _horizontal(v, up):
    return v - np.dot(v, up) * up


def left_from_names(names: List[str], pos: np.ndarray, up: np.ndarray) -> np.ndarray:
    index = {}
    for i, nm in enumerate(names):
        index.setdefault(nm, i)
    left = np.zeros(3)
    for i, nm in enumerate(names):
        for cand, side in mirror_candidates(nm):
            k = index.get(cand, -1)
            if k < 0 or k == i:
                continue
            left += side * (pos[i] - pos[k])
            break
    return _horizontal(left, up)


def forward_from_toes(parents, pos, up, height) -> np.ndarray:
    n = len(parents)
    nchild = np.zeros(n, int)
    for p in parents:
        if p >= 0:
            nchild[p] += 1
    lowest = [-1, -1]
    for j in range(n):
        if nchild[j]:
            continue
        h = pos[j] @ up
        if lowest[0] < 0 or h < pos[lowest[0]] @ up:
            lowest = [j, lowest[0]]
        elif lowest[1] < 0 or h < pos[lowest[1]] @ up:
            lowest[1] = j
    fwd = np.zeros(3)
    for leaf in lowest:
        if leaf < 0:
            continue
        a = parents[leaf]
        while a >= 0:
            d = _horizontal(pos[leaf] - pos[a], up)
            if np.linalg.norm(d) >= 0.02 * height:
                fwd += d
                break
            a = parents[a]
    return fwd


def frame_change(up: str, forward: str) -> np.ndarray:
    u, f = axis_vector(up), axis_vector(forward)
    l = np.cross(u, f)
    return np.stack([l, u, f], 0)  # rows: m @ l = +X, m @ u = +Y, m @ f = +Z


def infer_unit(height: float, pelvis_height: float):
    if not (height > 1e-9 and np.isfinite(height)):
        return 1.0, "metres (degenerate skeleton)"
    for mpu, name in UNITS:
        h, p = height * mpu, pelvis_height * mpu
        if h < 1.25 or h > 2.25:
            continue
        if pelvis_height >= 0 and (p < 0.65 or p > 1.15):
            continue
        return mpu, name
    return 1.7 / height, "normalised"


def resolve(names, parents, offsets, explicit_scale: float = 0.0, file_scale: float = 0.0,
            file_unit_name: str = "file", up: Optional[str] = None, forward: Optional[str] = None) -> Resolved:
    """Works out (or takes) up, forward and scale for a rest skeleton in file units."""
    offsets = np.asarray(offsets, dtype=np.float64)
    pos = rest_positions(parents, offsets)
    if up is None:
        up = infer_up(parents, pos)
    u = axis_vector(up)
    h = pos @ u
    lowest, height = h.min(), h.max() - h.min()
    if forward is None:
        left = left_from_names(list(names), pos, u)
        if np.linalg.norm(left) > 1e-3 * height:
            forward = snap_to_axis(np.cross(axis_vector(snap_to_axis(left)), u))
        else:
            f = forward_from_toes(parents, pos, u, height)
            forward = snap_to_axis(f) if np.linalg.norm(f) > 1e-9 else None
            if forward is not None and abs(axis_vector(forward) @ u) > 0.5:
                forward = None
        if forward is None:
            z, y = np.array([0.0, 0, 1]), np.array([0.0, 1, 0])
            forward = snap_to_axis((-y if u[2] > 0 else y) if abs(u @ z) > 0.5 else z)
    if abs(axis_vector(forward) @ u) > 0.5:
        raise ValueError(f"up {up} and forward {forward} are not perpendicular")
    m = frame_change(up, forward)
    if explicit_scale > 0:
        scale, unit = explicit_scale, "explicit"
    elif file_scale > 0:
        scale, unit = file_scale, file_unit_name
    else:
        pelvis = find_pelvis(parents)
        ph = pos[pelvis] @ u - lowest if pelvis >= 0 else -1.0
        scale, unit = infer_unit(height, ph)
    return Resolved(scale, unit, up, forward, m, height)
