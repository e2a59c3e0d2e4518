"""Independent BVH reader: file -> skeleton + local rotations in the shared output
convention (metres, Y up, +X = the file's horizontal axes kept, see
docs/CONVENTIONS.md), FK to positions, resampling to one rate, and dropping
synthetic T-pose frames.

Why independent of the C++ reader: the two implementations check each other
(training/tests/test_reader_parity.py); they share only the written rules: what
include/upe/io/bvh.hpp accepts (its header comment) and docs/CONVENTIONS.md.

What is accepted (as in the C++ reader):
* HIERARCHY / ROOT / JOINT / End Site / OFFSET / CHANNELS / MOTION / "Frames:" /
  "Frame Time:", keywords in any case; CRLF or LF; blank lines and comment lines
  ('#' or '//' first) anywhere. One ROOT. A joint's name is the rest of its line.
* Any subset and order of the six channels per joint (0..6, no duplicates), on any
  joint but End Sites. Each frame is one line with exactly the channel count.

BVH semantics used here:
* Every joint's local transform is T(t) R, with R = product of its rotation
  channels in file order (``Zrotation Yrotation Xrotation`` -> Rz Ry Rx; missing
  axes are zero) and t = its OFFSET with each listed position channel replacing
  that component. Joint 0's t is ``Motion.root``; when a non-root joint has
  position channels, ``Motion.local_translations`` holds every joint's t.
* ``End Site`` blocks become leaf joints named ``<parent>_end`` with no channels;
  they take part in the convention inference and FK, like in the C++ reader.
* Up, unit and facing come from the animation (conventions.resolve on the
  sampled frames; the rest pose for a file without frames).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from . import conventions
from .rotations import axis_rotation, matrix_to_quat_fast, quat_nlerp, quat_to_matrix

TARGET_FPS = 30.0
MAX_JOINTS = 1024  # upe::Skeleton::kMaxJoints, End Sites included
_CHANNELS = {c.lower(): c for c in ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")}


class BvhError(ValueError):
    """A file the reader does not accept; the message names the line."""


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
    end sites); root: joint 0's local translation [F, 3] in metres;
    local_translations: every joint's local translation [F, J, 3] in metres, only
    when a non-root joint has position channels (None: the offsets)."""

    skeleton: Skeleton
    rotations: np.ndarray
    root: np.ndarray
    fps: float
    source_path: str = ""
    resolved: Optional[conventions.Resolved] = None
    dropped_frames: List[int] = field(default_factory=list)
    local_translations: Optional[np.ndarray] = None

    @property
    def frame_count(self) -> int:
        return self.rotations.shape[0]


@dataclass
class RawBvh:
    skeleton: Skeleton  # file units / axes
    channels: List[List[str]]  # per joint, canonical spelling ("Xrotation", ...)
    frame_time: float
    data: np.ndarray  # [F, C] channel values in file order

    @property
    def has_local_translations(self) -> bool:
        return any(c.endswith("position") for ch in self.channels[1:] for c in ch)


def _is_blank_or_comment(line: str) -> bool:
    t = line.strip()
    return not t or t[0] == "#" or t.startswith("//")


def _number(tok: str) -> Optional[float]:
    """A whole token as a finite number (a leading '+' allowed), else None."""
    try:
        v = float(tok)
    except ValueError:
        return None
    return v if np.isfinite(v) and "_" not in tok else None


class _Tokens:
    """Whitespace tokens of the data lines (blank and comment lines skipped), with
    the line each came from, and the rest of the current line on demand."""

    def __init__(self, lines: List[str]):
        self.lines, self.next_line, self.rest, self.line = lines, 0, "", 0

    def next(self) -> Optional[str]:
        while True:
            parts = self.rest.split(None, 1)
            if parts:
                self.rest = parts[1] if len(parts) > 1 else ""
                return parts[0]
            if not self.next_data_line():
                return None

    def next_data_line(self) -> bool:
        """Moves to the next data line (kept in ``rest``); False at the end."""
        while self.next_line < len(self.lines):
            l = self.lines[self.next_line]
            self.next_line += 1
            self.line = self.next_line
            if not _is_blank_or_comment(l):
                self.rest = l
                return True
        self.rest = ""
        return False

    def rest_of_line(self) -> str:
        r, self.rest = self.rest.strip(), ""
        return r


def _err(line: int, what: str) -> BvhError:
    return BvhError(f"BVH line {line}: {what}")


def _parse_hierarchy(tk: _Tokens):
    names, parents, offsets, ends, channels = [], [], [], [], []
    has_offset: List[bool] = []
    opened_at: List[int] = []
    stack: List[int] = []

    def open_joint(end_site: bool):
        line = tk.line
        name = tk.rest_of_line()
        brace = name.endswith("{")
        if brace:  # "JOINT Hips {"
            name = name[:-1].strip()
        parent = stack[-1] if stack else -1
        if end_site:
            if name.lower() != "site":
                raise _err(line, "expected 'End Site'")
            name = names[parent] + "_end"
        elif not name:
            raise _err(line, "joint without a name")
        if len(names) >= 2 * MAX_JOINTS:
            raise _err(line, f"more than {2 * MAX_JOINTS} joints")
        if name in names:
            raise _err(line, f"joint name '{name}' is used twice")
        names.append(name), parents.append(parent), offsets.append(np.zeros(3)), ends.append(end_site)
        channels.append([]), has_offset.append(False), opened_at.append(line)
        if not brace:
            t = tk.next()
            if t is None:
                raise _err(tk.line, "missing '{' at the end of the file")
            if t != "{":
                raise _err(tk.line, f"expected '{{', found '{t}'")
        stack.append(len(names) - 1)

    t = tk.next()
    if t is None or t.lower() != "hierarchy":
        raise _err(tk.line, "expected 'HIERARCHY' at the start of the file")
    t = tk.next()
    if t is None or t.lower() != "root":
        raise _err(tk.line, "expected 'ROOT' after HIERARCHY")
    open_joint(False)
    while stack:
        j = stack[-1]
        t = tk.next()
        if t is None:
            raise _err(tk.line, f"end of file, missing '}}' for '{names[j]}' opened at line {opened_at[j]}")
        tl = t.lower()
        if t == "}":
            if not has_offset[j]:
                raise _err(tk.line, "block closed without an OFFSET")
            stack.pop()
        elif tl == "offset":
            if has_offset[j]:
                raise _err(tk.line, "a second OFFSET in one block")
            v = []
            for _ in range(3):
                x = tk.next()
                if x is None:
                    raise _err(tk.line, "end of file inside OFFSET")
                n = _number(x)
                if n is None:
                    raise _err(tk.line, f"OFFSET needs 3 numbers, found '{x}'")
                v.append(n)
            offsets[j], has_offset[j] = np.array(v), True
        elif tl == "channels":
            if ends[j]:
                raise _err(tk.line, "an End Site cannot have CHANNELS")
            if channels[j]:
                raise _err(tk.line, "a second CHANNELS in one block")
            x = tk.next()
            if x is None:
                raise _err(tk.line, "end of file inside CHANNELS")
            try:
                count = int(x[1:] if x.startswith("+") else x)
            except ValueError:
                count = -1
            if not 0 <= count <= 6 or "_" in x:
                raise _err(tk.line, f"CHANNELS needs a count 0..6, found '{x}'")
            ch = []
            for _ in range(count):
                x = tk.next()
                if x is None:
                    raise _err(tk.line, "end of file inside CHANNELS")
                c = _CHANNELS.get(x.lower())
                if c is None:
                    raise _err(tk.line, f"unknown channel '{x}'")
                if c in ch:
                    raise _err(tk.line, "a channel is listed twice")
                ch.append(c)
            channels[j] = ch
        elif tl in ("joint", "end"):
            if ends[j]:
                raise _err(tk.line, "an End Site cannot have children")
            open_joint(tl == "end")
        elif tl == "motion":
            raise _err(tk.line, "'MOTION' before the hierarchy is closed (missing '}')")
        else:
            raise _err(tk.line, f"expected OFFSET, CHANNELS, JOINT, End Site or '}}', found '{t}'")
    t = tk.next()
    if t is None:
        raise _err(tk.line, "missing 'MOTION' after the hierarchy")
    if t.lower() == "root":
        raise _err(tk.line, "a second ROOT is not supported (one skeleton per file)")
    if t.lower() != "motion":
        raise _err(tk.line, f"expected 'MOTION' after the hierarchy, found '{t}'")
    if tk.rest_of_line():
        raise _err(tk.line, "unexpected text after 'MOTION'")
    if len(names) > MAX_JOINTS:
        raise BvhError(f"BVH: {len(names)} joints, the maximum is {MAX_JOINTS}")
    sk = Skeleton(names, parents, np.array(offsets, dtype=np.float64).reshape(-1, 3), np.array(ends, dtype=bool))
    return sk, channels


def _motion_header(tk: _Tokens):
    """(frames, frame time) from the "Frames:" and "Frame Time:" lines."""
    if not tk.next_data_line():
        raise _err(tk.line, "missing 'Frames:' after MOTION")
    parts = tk.rest.split(None, 1)
    value = parts[1].strip() if len(parts) > 1 else ""
    if parts[0].lower() == "frames" and value.startswith(":"):
        value = value[1:].strip()
    elif parts[0].lower() != "frames:":
        raise _err(tk.line, "expected 'Frames:'")
    v = value[1:] if value.startswith("+") else value
    if not (v.isdigit() and v.isascii()) or int(v) > 100000000:
        raise _err(tk.line, "bad frame count")
    frames = int(v)
    if not tk.next_data_line():
        raise _err(tk.line, "missing 'Frame Time:'")
    parts = tk.rest.split(None, 2)
    t1, t2 = (parts + ["", ""])[:2]
    value = parts[2].strip() if len(parts) > 2 else ""
    if t2.lower() == "time" and value.startswith(":"):
        value = value[1:].strip()
    elif t1.lower() != "frame" or t2.lower() != "time:":
        raise _err(tk.line, "expected 'Frame Time:'")
    ft = _number(value) if value and len(value.split()) == 1 else None
    if ft is None or not ft > 0:
        raise _err(tk.line, "bad frame time")
    tk.rest = ""
    return frames, ft


def parse(text: str) -> RawBvh:
    """Parses BVH text (the module docstring says what is accepted); BvhError
    names the line of what is not. The frame lines are parsed by numpy."""
    lines = text.split("\n")
    tk = _Tokens(lines)
    sk, channels = _parse_hierarchy(tk)
    nframes, frame_time = _motion_header(tk)
    nch = sum(len(c) for c in channels)
    if nframes > 0 and nch == 0:
        raise _err(tk.line, "frames given but the hierarchy has no channels")
    rows, numbers = [], []  # line numbers and text of the frame lines
    for k in range(tk.next_line, len(lines)):
        if not _is_blank_or_comment(lines[k]):
            rows.append(k + 1)
            numbers.append(lines[k])
    if len(numbers) < nframes:
        raise _err(len(lines), f"the file ends after {len(numbers)} frames, but 'Frames:' says {nframes}")
    if len(numbers) > nframes:
        raise _err(rows[nframes], f"more frame lines than 'Frames: {nframes}'")
    if nframes == 0:
        data = np.zeros((0, nch))
    else:
        try:
            data = np.loadtxt(numbers, dtype=np.float64, comments=None, ndmin=2)
        except ValueError:
            data = None
        if data is None or data.shape[1] != nch or not np.isfinite(data).all():
            for f, (ln, l) in enumerate(zip(rows, numbers)):  # the slow path finds the bad line
                toks = l.split()
                for x in toks:
                    if _number(x) is None:
                        raise _err(ln, f"bad number '{x}' in frame {f}")
                if len(toks) != nch:
                    raise _err(ln, f"frame {f} has {len(toks)} values, expected {nch}")
            raise BvhError("BVH: frame lines not understood")  # not reached
    return RawBvh(sk, channels, frame_time, data)


def _local_transforms(raw: RawBvh, rows=None):
    """Local rotations [F, J, 3, 3] and translations [F, J, 3] in file units/axes of
    the frames ``rows`` (all by default); a file without frames gives its rest pose
    (one frame: identity rotations, the offsets)."""
    sk = raw.skeleton
    data = raw.data if rows is None else raw.data[rows]
    if raw.data.shape[0] == 0:
        data = np.zeros((1, raw.data.shape[1]))
    F, J = data.shape[0], sk.joint_count
    rot = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
    trans = np.broadcast_to(sk.offsets, (F, J, 3)).copy()
    col = 0
    for j, ch in enumerate(raw.channels):
        r = None
        for k, c in enumerate(ch):
            v = data[:, col + k]
            if c.endswith("position"):
                trans[:, j, "XYZ".index(c[0])] = v
            else:  # intrinsic, in the listed order: R = R_first @ R_second @ ...
                a = axis_rotation(c[0], np.deg2rad(v))
                r = a if r is None else r @ a
        if r is not None:
            rot[:, j] = r
        col += len(ch)
    return rot, trans


def file_samples(raw: RawBvh):
    """(sampled frame indices, world joints [S, J, 3] in file units and axes): the
    input of conventions.resolve. No frames: [-1] (the rest pose, as the C++
    convention::Samples marks it) and the rest pose."""
    frames = conventions.sample_frames(raw.data.shape[0])
    rot, trans = _local_transforms(raw, frames if frames else None)
    return frames or [-1], conventions.fk_world(raw.skeleton.parents, rot, trans)


def resolve(raw: RawBvh, scale: float = 0.0, up: Optional[str] = None,
            forward: Optional[str] = None) -> conventions.Resolved:
    """The file's conventions (docs/CONVENTIONS.md) from its sampled frames."""
    frames, samples = file_samples(raw)
    sk = raw.skeleton
    return conventions.resolve(sk.names, sk.parents, samples, explicit_scale=scale, up=up, forward=forward,
                               frames=frames)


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
    if not rot_cols:
        return []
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


def convert(raw: RawBvh, res: conventions.Resolved, rows=None, path: str = "") -> Motion:
    """The frames ``rows`` (all by default; the rest pose as one frame for a file
    without frames) in the output convention given by ``res``: offsets and
    translations become scale * M v, rotations M R M^T."""
    sk = raw.skeleton
    rot, trans = _local_transforms(raw, rows)
    m = res.m
    rot = m @ rot @ m.T
    trans = res.scale * trans @ m.T
    out_sk = Skeleton(list(sk.names), list(sk.parents), res.scale * sk.offsets @ m.T, sk.is_end_site.copy())
    local = trans if raw.has_local_translations else None
    return Motion(out_sk, rot, trans[:, 0].copy(), 1.0 / raw.frame_time, path, res, [], local)


def to_motion(raw: RawBvh, scale: float = 0.0, up: Optional[str] = None, forward: Optional[str] = None,
              drop_tpose: bool = True, path: str = "") -> Motion:
    """Converts a parsed file to the output convention (docs/CONVENTIONS.md): the
    conventions come from the sampled frames (conventions.ConventionError when
    they cannot be inferred), synthetic leading T-pose frames are dropped.
    A file without frames gives a motion with no frames."""
    res = resolve(raw, scale=scale, up=up, forward=forward)
    F = raw.data.shape[0]
    dropped = synthetic_tpose_frames(raw) if drop_tpose else []
    keep = np.setdiff1d(np.arange(F), dropped)
    mo = convert(raw, res, keep, path)
    if F == 0:  # convert gave the rest pose as one frame
        mo.rotations, mo.root = mo.rotations[:0], mo.root[:0]
        mo.local_translations = None if mo.local_translations is None else mo.local_translations[:0]
    mo.dropped_frames = dropped
    return mo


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
    local = motion.local_translations
    if local is not None:
        local = (1 - w[:, None, None]) * local[i0] + w[:, None, None] * local[i1]
    return Motion(motion.skeleton, rot, root, fps, motion.source_path, motion.resolved, motion.dropped_frames,
                  local)


def fk(motion: Motion, rest: bool = False):
    """World joint positions [F, J, 3] (metres) and world rotations [F, J, 3, 3].
    ``rest=True`` gives the single rest pose (identity rotations, root at its offset).
    Local translations (position channels on non-root joints) replace the offsets."""
    sk = motion.skeleton
    local = None
    if rest:
        rot = np.broadcast_to(np.eye(3), (1, sk.joint_count, 3, 3))
        root = sk.offsets[None, 0]
    else:
        rot, root, local = motion.rotations, motion.root, motion.local_translations
    F, J = rot.shape[0], sk.joint_count
    gpos = np.zeros((F, J, 3))
    grot = np.zeros((F, J, 3, 3))
    for j, p in enumerate(sk.parents):
        if p < 0:
            gpos[:, j] = root
            grot[:, j] = rot[:, j]
        else:
            if local is None:
                gpos[:, j] = gpos[:, p] + np.einsum("fab,b->fa", grot[:, p], sk.offsets[j])
            else:
                gpos[:, j] = gpos[:, p] + np.einsum("fab,fb->fa", grot[:, p], local[:, j])
            grot[:, j] = grot[:, p] @ rot[:, j]
    return gpos, grot


def read(path: str) -> RawBvh:
    with open(path, "r", encoding="utf-8", errors="replace", newline="") as fh:
        return parse(fh.read())


def load(path: str, fps: Optional[float] = TARGET_FPS, scale: float = 0.0, source_fps: Optional[float] = None,
         drop_tpose: bool = True, up: Optional[str] = None, forward: Optional[str] = None) -> Motion:
    """Reads a BVH file into the output convention, optionally resampled to ``fps``.
    ``scale`` (metres per file unit) overrides unit inference, ``up`` / ``forward``
    (file axes like "+Z") the axis inference; ``source_fps`` overrides the header's
    Frame Time (see dataset.SUBSETS for the known cases)."""
    m = to_motion(read(path), scale=scale, up=up, forward=forward, drop_tpose=drop_tpose, path=path)
    if source_fps:
        m.fps = source_fps
    return resample(m, fps) if fps else m
