"""Independent BVH reader: file -> skeleton + local rotations in the shared output
convention (metres, Y up, facing +Z, +X = character's left), FK to positions,
resampling to one rate, and dropping synthetic T-pose frames.

Why independent of the C++ reader: the two implementations check each other; they
share only the conventions (upe_train.conventions mirrors include/upe/motion.hpp).

BVH semantics used here:
* Every joint's local transform is T(offset) R, with R = product of its rotation
  channels in file order (``Zrotation Yrotation Xrotation`` -> Rz Ry Rx).
* Position channels *replace* the OFFSET as the joint's local translation (the
  root of every staged file has a zero OFFSET, so "replace" and "add" agree there).
* ``End Site`` blocks become leaf joints named ``<parent>_end`` with no channels;
  they take part in unit inference (height) and FK, like in the C++ reader.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from . import conventions
from .rotations import euler_to_matrix, matrix_to_quat_fast, quat_nlerp, quat_to_matrix

TARGET_FPS = 30.0


@dataclass
class Skeleton:
    names: List[str]
    parents: List[int]
    offsets: np.ndarray  # [J, 3]
    is_end_site: np.ndarray  # [J] bool

    @property
    def joint_count(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)


@dataclass
class Motion:
    """A clip in the output convention. rotations: local [F, J, 3, 3] (identity for
    end sites); root: joint 0's local translation [F, 3] in metres."""

    skeleton: Skeleton
    rotations: np.ndarray
    root: np.ndarray
    fps: float
    source_path: str = ""
    resolved: Optional[conventions.Resolved] = None
    dropped_frames: List[int] = field(default_factory=list)

    @property
    def frame_count(self) -> int:
        return self.rotations.shape[0]


@dataclass
class RawBvh:
    skeleton: Skeleton  # file units / axes
    channels: List[List[str]]  # per joint
    frame_time: float
    data: np.ndarray  # [F, C] channel values in file order


def parse(text: str) -> RawBvh:
    """Parses BVH text (any whitespace, 3 or 6 channels per joint, End Sites)."""
    tokens = text.split()
    i = 0
    names, parents, offsets, ends, channels = [], [], [], [], []
    stack: List[int] = []
    if tokens[0].upper() != "HIERARCHY":
        raise ValueError("not a BVH file (no HIERARCHY)")
    i = 1
    while i < len(tokens):
        t = tokens[i]
        tu = t.upper()
        if tu in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            offsets.append(np.zeros(3)), ends.append(False), channels.append([])
            i += 2
        elif tu == "END":  # End Site
            par = stack[-1]
            names.append(names[par] + "_end")
            parents.append(par)
            offsets.append(np.zeros(3)), ends.append(True), channels.append([])
            i += 2
        elif t == "{":
            stack.append(len(names) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif tu == "OFFSET":
            offsets[stack[-1]] = np.array([float(x) for x in tokens[i + 1 : i + 4]])
            i += 4
        elif tu == "CHANNELS":
            n = int(tokens[i + 1])
            channels[stack[-1]] = tokens[i + 2 : i + 2 + n]
            i += 2 + n
        elif tu == "MOTION":
            i += 1
            break
        else:
            raise ValueError(f"unexpected token {t!r} in HIERARCHY")
    # MOTION: "Frames: N" "Frame Time: dt" then numbers.
    if tokens[i].rstrip(":").upper() != "FRAMES":
        raise ValueError("MOTION section without Frames:")
    nframes = int(tokens[i + 1] if tokens[i].endswith(":") else tokens[i + 2])
    i += 2 if tokens[i].endswith(":") else 3
    if not (tokens[i].upper() == "FRAME" and tokens[i + 1].upper().startswith("TIME")):
        raise ValueError("MOTION section without Frame Time:")
    i += 2 if tokens[i + 1].endswith(":") else 3
    frame_time = float(tokens[i])
    i += 1
    nch = sum(len(c) for c in channels)
    values = np.array(tokens[i : i + nframes * nch], dtype=np.float64)
    if values.size != nframes * nch:
        nframes = values.size // nch  # tolerate a truncated last frame
        values = values[: nframes * nch]
    sk = Skeleton(names, parents, np.array(offsets), np.array(ends, dtype=bool))
    return RawBvh(sk, channels, frame_time, values.reshape(nframes, nch))


def _local_transforms(raw: RawBvh):
    """Local rotations [F, J, 3, 3] and translations [F, J, 3] in file units/axes."""
    sk = raw.skeleton
    F, J = raw.data.shape[0], sk.joint_count
    rot = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
    trans = np.broadcast_to(sk.offsets, (F, J, 3)).copy()
    col = 0
    for j, ch in enumerate(raw.channels):
        vals = raw.data[:, col : col + len(ch)]
        col += len(ch)
        rnames = [c for c in ch if c.lower().endswith("rotation")]
        pnames = [c for c in ch if c.lower().endswith("position")]
        if rnames:
            order = "".join(c[0].upper() for c in rnames)
            idx = [ch.index(c) for c in rnames]
            rot[:, j] = euler_to_matrix(vals[:, idx], order)
        if pnames:
            for c in pnames:
                trans[:, j, "XYZ".index(c[0].upper())] = vals[:, ch.index(c)]
    return rot, trans


def synthetic_tpose_frames(raw: RawBvh, max_check: int = 2) -> List[int]:
    """Leading frames that are synthetic rest/T-poses rather than capture.

    A frame is synthetic when (every rotation channel is a whole number of degrees
    -- cgspeed MB's added T-pose ``-21 0 0 ... 8`` -- or the root's rotation channels
    are exactly 0 -- cgspeed Daz's rest frame, whose other channels hold small
    non-integer values) *and* the pose jumps to the next frame by more than 5
    degrees on some channel. Real capture never has exact zeros or only integers.
    This flags frame 0 of every cgspeed Daz file, acRNN's included: acRNN salsa
    01-07 have one frame more than beemsoft's T-pose-free 60_01-07 (data README).
    Only the first ``max_check`` frames are examined."""
    rot_cols = []
    col = 0
    for ch in raw.channels:
        for c in ch:
            if c.lower().endswith("rotation"):
                rot_cols.append(col)
            col += 1
    r = raw.data[:, rot_cols]
    root_cols = [i for i, c in enumerate(raw.channels[0]) if c.lower().endswith("rotation")]
    dropped = []
    for f in range(min(max_check, r.shape[0] - 1)):
        integral = np.all(np.abs(r[f] - np.round(r[f])) < 1e-6)
        root_zero = bool(root_cols) and np.all(raw.data[f, root_cols] == 0.0)
        jump = np.max(np.abs(r[f + 1] - r[f])) > 5.0
        if (integral or root_zero) and jump:
            dropped.append(f)
        else:
            break
    return dropped


def to_motion(raw: RawBvh, scale: float = 0.0, up: Optional[str] = None, forward: Optional[str] = None,
              drop_tpose: bool = True, path: str = "") -> Motion:
    """Converts a parsed file to the output convention (see module docstring)."""
    sk = raw.skeleton
    res = conventions.resolve(sk.names, sk.parents, sk.offsets, explicit_scale=scale, up=up, forward=forward)
    rot, trans = _local_transforms(raw)
    m = res.m
    rot = m @ rot @ m.T
    root = res.scale * trans[:, 0] @ m.T
    if any(len(c) > 0 and any(x.lower().endswith("position") for x in c) for c in raw.channels[1:]):
        raise NotImplementedError("translation channels on non-root joints")  # none in shared/data
    offsets = res.scale * sk.offsets @ m.T
    dropped = synthetic_tpose_frames(raw) if drop_tpose else []
    keep = np.setdiff1d(np.arange(rot.shape[0]), dropped)
    out_sk = Skeleton(list(sk.names), list(sk.parents), offsets, sk.is_end_site.copy())
    return Motion(out_sk, rot[keep], root[keep], 1.0 / raw.frame_time, path, res, dropped)


def snap_fps(fps: float) -> float:
    """Rounds a header rate like 1/0.0083333 = 120.0005 to 120 (within 0.05%)."""
    r = round(fps)
    return float(r) if abs(fps - r) < 5e-4 * fps else fps


def resample(motion: Motion, fps: float = TARGET_FPS, source_fps: Optional[float] = None) -> Motion:
    """Resamples to ``fps`` over [0, duration]: rotations by quaternion nlerp,
    the root linearly. An integer ratio (120 -> 30) picks frames exactly."""
    src = snap_fps(source_fps or motion.fps)
    F = motion.frame_count
    if F == 0:
        return motion
    duration = (F - 1) / src
    n = int(np.floor(duration * fps + 1e-9)) + 1
    t = np.arange(n) * (src / fps)
    i0 = np.minimum(np.floor(t + 1e-9).astype(int), F - 1)
    i1 = np.minimum(i0 + 1, F - 1)
    w = np.clip(t - i0, 0.0, 1.0)
    w[w < 1e-9] = 0.0
    if np.all(w == 0):
        rot, root = motion.rotations[i0], motion.root[i0]
    else:
        q = matrix_to_quat_fast(motion.rotations)
        qq = quat_nlerp(q[i0], q[i1], w[:, None, None])
        rot = quat_to_matrix(qq)
        exact = w == 0
        rot[exact] = motion.rotations[i0[exact]]
        root = (1 - w[:, None]) * motion.root[i0] + w[:, None] * motion.root[i1]
    return Motion(motion.skeleton, rot, root, fps, motion.source_path, motion.resolved, motion.dropped_frames)


def fk(motion: Motion, rest: bool = False):
    """World joint positions [F, J, 3] (metres) and world rotations [F, J, 3, 3].
    ``rest=True`` gives the single rest pose (identity rotations, root at its offset)."""
    sk = motion.skeleton
    if rest:
        rot = np.broadcast_to(np.eye(3), (1, sk.joint_count, 3, 3))
        root = sk.offsets[None, 0]
    else:
        rot, root = motion.rotations, motion.root
    F, J = rot.shape[0], sk.joint_count
    gpos = np.zeros((F, J, 3))
    grot = np.zeros((F, J, 3, 3))
    for j, p in enumerate(sk.parents):
        if p < 0:
            gpos[:, j] = root
            grot[:, j] = rot[:, j]
        else:
            gpos[:, j] = gpos[:, p] + np.einsum("fab,b->fa", grot[:, p], sk.offsets[j])
            grot[:, j] = grot[:, p] @ rot[:, j]
    return gpos, grot


def load(path: str, fps: Optional[float] = TARGET_FPS, scale: float = 0.0, source_fps: Optional[float] = None,
         drop_tpose: bool = True) -> Motion:
    """Reads a BVH file into the output convention, optionally resampled to ``fps``.
    ``scale`` (metres per file unit) overrides unit inference; ``source_fps``
    overrides the header's Frame Time (see dataset.SUBSETS for the known cases)."""
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        raw = parse(fh.read())
    m = to_motion(raw, scale=scale, drop_tpose=drop_tpose, path=path)
    if source_fps:
        m.fps = source_fps
    return resample(m, fps) if fps else m
