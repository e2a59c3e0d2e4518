"""ASF/AMC (Acclaim, CMU) reader -> bvh.Motion in the output convention, a port of
the layout and rotation rules of include/upe/io/asf_amc.hpp (docstring there):

* joint 0 "root" at :root position; every bone b is a joint at the START of b
  (offset = parent.direction * parent.length, zero under the root); a bone without
  children also gets "<bone>_end" at its tip. Depth-first, children in listed order.
* rotations "first listed, first applied": C = R(o2) R(o1) R(o0) from `axis`,
  M likewise from the AMC dofs, local rotation L = C M C^-1; the root uses
  `orientation` with the root `axis` order and its RX/RY/RZ; TX/TY/TZ = absolute
  root translation (missing ones from `position`).
* lengths: inches / `:units length` (CMU 0.45; the file states its unit, so the
  unit is not inferred); angles deg|rad (AMC :RADIANS / :DEGREES override); AMC
  has no rate: 120 Hz (CMU) unless given.
* up, the axis change and facing: conventions.resolve on the sampled AMC frames
  (the rest pose for an AMC without frames), as for BVH (docs/CONVENTIONS.md).
* comment lines start with '#' or '//'; tx/ty/tz/l dofs on bones are refused
  (as in C++).
"""

from __future__ import annotations

from typing import Dict, List, Optional

import numpy as np

from . import bvh, conventions
from .rotations import axis_rotation


def _rot(order: str, angles_rad) -> np.ndarray:
    """angles_rad [..., 3] indexed by axis (x, y, z); first listed applied first."""
    a = np.asarray(angles_rad, np.float64)
    r = np.broadcast_to(np.eye(3), a.shape[:-1] + (3, 3)).copy()
    for ax in order:
        r = axis_rotation(ax, a[..., "XYZ".index(ax)]) @ r
    return r


def _lines(text: str) -> List[str]:
    out = []
    for l in text.split("\n"):  # a lone '\r' is blank, not a line break (as in C++)
        t = l.strip()
        if t and not t.startswith("#") and not t.startswith("//"):
            out.append(t)
    return out


def parse_asf(text: str) -> Dict:
    bones = [dict(name="root", direction=np.zeros(3), length=0.0, axis=np.zeros(3), order="XYZ", dofs=[],
                  children=[])]
    length_unit, angle = 1.0, np.pi / 180
    root_pos, root_dofs = np.zeros(3), []
    sec = None
    cur = None
    hier = []
    for l in _lines(text):
        t = l.split()
        if t[0].startswith(":"):
            sec = t[0][1:].lower()
            if sec == "units" or sec == "root" or sec in ("bonedata", "hierarchy"):
                pass
            continue
        k = t[0].lower()
        if sec == "units":
            if k == "length":
                length_unit = float(t[1])
            elif k == "angle":
                angle = 1.0 if t[1].lower().startswith("rad") else np.pi / 180
        elif sec == "root":
            if k == "order":
                root_dofs = [x.lower() for x in t[1:]]
            elif k == "axis":
                bones[0]["order"] = t[1].upper()
            elif k == "position":
                root_pos = np.array([float(x) for x in t[1:4]])
            elif k == "orientation":
                bones[0]["axis"] = np.array([float(x) for x in t[1:4]])
        elif sec == "bonedata":
            if k == "begin":
                cur = dict(name="", direction=np.zeros(3), length=0.0, axis=np.zeros(3), order="XYZ", dofs=[],
                           children=[])
            elif k == "end":
                bones.append(cur)
                cur = None
            elif cur is not None:
                if k == "name":
                    cur["name"] = t[1]
                elif k == "direction":
                    cur["direction"] = np.array([float(x) for x in t[1:4]])
                elif k == "length":
                    cur["length"] = float(t[1])
                elif k == "axis":
                    cur["axis"] = np.array([float(x) for x in t[1:4]])
                    cur["order"] = t[4].upper()
                elif k == "dof":
                    cur["dofs"] = [x.lower() for x in t[1:]]
                    bad = [d for d in cur["dofs"] if d not in ("rx", "ry", "rz")]
                    if bad:
                        raise ValueError(f"ASF: bone '{cur['name']}' has the unsupported dof '{bad[0]}'")
        elif sec == "hierarchy":
            if k not in ("begin", "end"):
                hier.append(t)
    idx = {b["name"]: i for i, b in enumerate(bones)}
    parent = [-1] * len(bones)
    for t in hier:
        p = idx[t[0]]
        for c in t[1:]:
            bones[p]["children"].append(idx[c])
            parent[idx[c]] = p
    bones[0]["dofs"] = root_dofs
    return dict(bones=bones, parent=parent, length_unit=length_unit, angle=angle, root_pos=root_pos)


def skeleton_layout(asf: Dict):
    """(names, parents, offsets [J, 3] file units, is_end, joint_of_bone) in the C++ order."""
    bones, parent = asf["bones"], asf["parent"]
    order, stack = [], [0]
    while stack:
        b = stack.pop()
        order.append(b)
        stack.extend(reversed(bones[b]["children"]))
    names, parents, offsets, ends, jb = [], [], [], [], {}
    for b in order:
        rb = bones[b]
        pj = -1 if b == 0 else jb[parent[b]]
        if b == 0:
            off = asf["root_pos"]
        else:
            pb = bones[parent[b]]
            off = np.zeros(3) if parent[b] == 0 else pb["direction"] * pb["length"]
        jb[b] = len(names)
        names.append(rb["name"]), parents.append(pj), offsets.append(np.array(off, float)), ends.append(False)
        if b != 0 and not rb["children"]:
            names.append(rb["name"] + "_end"), parents.append(jb[b])
            offsets.append(rb["direction"] * rb["length"]), ends.append(True)
    return names, parents, np.array(offsets), np.array(ends), jb


def parse_amc(text: str, asf: Dict):
    """Per bone name: [F, dofs] values (file units / angle units), and the angle factor."""
    angle = asf["angle"]
    frames: List[Dict[str, List[float]]] = []
    for l in _lines(text):
        if l.startswith(":"):
            if l.upper().startswith(":RADIANS"):
                angle = 1.0
            elif l.upper().startswith(":DEGREES"):
                angle = np.pi / 180
            continue
        t = l.split()
        if len(t) == 1 and t[0].isdigit():
            frames.append({})
            continue
        frames[-1][t[0]] = [float(x) for x in t[1:]]
    return frames, angle


def file_unit(length_unit: float):
    """(metres per file unit, name) that an ASF's `:units length` states."""
    name = "cmu_units" if abs(length_unit - 0.45) < 1e-9 else "asf_inches_over_length"  # C++ names
    return 0.0254 / length_unit, name


def _local_transforms(asf: Dict, frames: List[Dict[str, List[float]]], angle: float, jb: Dict[int, int],
                      offsets: np.ndarray):
    """Local rotations [F, J, 3, 3] and translations [F, J, 3] in file units and
    axes; no frames: the rest pose as one frame."""
    F, J = max(len(frames), 1), len(offsets)
    rot = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
    trans = np.broadcast_to(offsets, (F, J, 3)).copy()
    if not frames:
        return rot, trans
    for b, rb in enumerate(asf["bones"]):
        if not rb["dofs"]:
            continue
        C = _rot(rb["order"], rb["axis"] * asf["angle"])
        vals = np.array([fr.get(rb["name"], [0.0] * len(rb["dofs"])) for fr in frames])  # [F, nd]
        ang = np.zeros((F, 3))
        order = ""
        for k, d in enumerate(rb["dofs"]):
            if d in ("rx", "ry", "rz"):
                ang[:, "xyz".index(d[1])] = vals[:, k] * angle
                order += d[1].upper()
            elif b == 0 and d in ("tx", "ty", "tz"):  # the root's absolute translation
                trans[:, 0, "xyz".index(d[1])] = vals[:, k]
        M = _rot(order or "XYZ", ang)
        rot[:, jb[b]] = C @ M @ C.T
    return rot, trans


def load(asf_path: str, amc_path: str, fps: Optional[float] = bvh.TARGET_FPS, source_fps: float = 120.0,
         scale: float = 0.0, up: Optional[str] = None, forward: Optional[str] = None,
         sampled_only: bool = False) -> bvh.Motion:
    """Reads an ASF/AMC pair into the output convention. ``sampled_only`` keeps
    only the frames the convention inference sampled (``resolved.sample_frames``),
    unresampled: what upe_train.inspect reports."""
    with open(asf_path, encoding="utf-8", errors="replace", newline="") as fh:
        asf = parse_asf(fh.read())
    with open(amc_path, encoding="utf-8", errors="replace", newline="") as fh:
        frames, angle = parse_amc(fh.read(), asf)
    names, parents, offsets, ends, jb = skeleton_layout(asf)
    sampled = conventions.sample_frames(len(frames))
    rot, trans = _local_transforms(asf, [frames[f] for f in sampled], angle, jb, offsets)
    samples = conventions.fk_world(parents, rot, trans)
    file_scale, unit = file_unit(asf["length_unit"])
    res = conventions.resolve(names, parents, samples, explicit_scale=scale, file_scale=file_scale,
                              file_unit_name=unit, up=up, forward=forward, frames=sampled or [-1])
    if not sampled_only:
        rot, trans = _local_transforms(asf, frames, angle, jb, offsets)
        if not frames:
            rot, trans = rot[:0], trans[:0]
    m = res.m
    rot = m @ rot @ m.T
    sk = bvh.Skeleton(names, parents, res.scale * offsets @ m.T, ends)
    mo = bvh.Motion(sk, rot, res.scale * trans[:, 0] @ m.T, source_fps, amc_path, res, [])
    return bvh.resample(mo, fps) if fps and not sampled_only else mo
