"""Up axis, unit, axis change and facing of a motion file, inferred from its
ANIMATION: the Python twin of ``upe::convention`` (include/upe/motion.hpp).
The rule is written once, in docs/CONVENTIONS.md; both implementations follow it
and training/tests/test_reader_parity.py checks that they agree on every file of
tests/data and shared/data. Change both or neither.

Summary (the document has the details):
* samples: frames 0, s, 2s, ... < F with s = (F + 63) // 64 (the rest pose when
  F = 0), world joints by FK in file units and axes, End Sites included;
* pelvis: the first joint with >= 2 children reached from the root through
  single-child links; its largest child subtree is the upper body;
* up: per sample, centroid(upper body) - centroid(other pelvis subtrees) snapped
  to a signed axis; a vote over the samples (>= 60% needed). A clip that is
  never upright (crawling throughout) looks like an upright figure in a turned
  world and needs its up axis given (the training pipeline takes the one its
  directory agrees on: dataset.load_bvh);
* height / unit: lower medians over the samples of the extent along up and of
  the pelvis above the lowest joint; the first plausible unit of metres, cm, mm,
  inches, CMU units, otherwise normalised to 1.7 m;
* axis change: the smallest rotation taking up to +Y (the file's horizontal axes
  kept), or the one taking a given forward axis to +Z;
* facing: from mirror-named joints (or the toes) at sample 0, reported only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

AXES = {"+X": (1, 0, 0), "-X": (-1, 0, 0), "+Y": (0, 1, 0), "-Y": (0, -1, 0), "+Z": (0, 0, 1), "-Z": (0, 0, -1)}
AXIS_ORDER = ["+X", "-X", "+Y", "-Y", "+Z", "-Z"]  # the vote's tie order
UNITS = [(1.0, "metres"), (0.01, "centimetres"), (0.001, "millimetres"), (0.0254, "inches"), (0.0254 / 0.45, "cmu_units")]
MAX_SAMPLES = 64
UP_MIN_SHARE = 0.6  # the winning up axis needs this share of the votes
NORMALISED_HEIGHT = 1.7  # metres, when no unit fits

# The file axis that becomes +Z under the minimal rotation taking up to +Y.
DEFAULT_FORWARD = {"+Y": "+Z", "-Y": "+Z", "+X": "+Z", "-X": "+Z", "+Z": "-Y", "-Z": "+Y"}


class ConventionError(ValueError):
    """A value of the convention could not be inferred; the message says which
    and asks for it to be given."""


@dataclass
class Resolved:
    scale: float  # metres per file unit
    unit_name: str
    source_up: str  # the file axis that became +Y
    source_forward: str  # the file axis that became +Z
    m: np.ndarray  # 3x3, target = m @ source (a proper rotation)
    source_height: float  # file units: lower median over the samples of the extent along up
    facing: str = "unknown"  # where the character looks at sample 0, a file axis (reported only)
    pelvis: int = -1
    sample_frames: List[int] = field(default_factory=list)
    up_votes: dict = field(default_factory=dict)  # axis -> votes (empty when up was given)


def axis_vector(a: str) -> np.ndarray:
    return np.array(AXES[a], dtype=np.float64)


def snap_to_axis(v: np.ndarray) -> Optional[str]:
    """Closest signed axis (ties x, then y, then z); None when |v|_1 <= 1e-12."""
    ax, ay, az = np.abs(v)
    if not ax + ay + az > 1e-12:
        return None
    if ax >= ay and ax >= az:
        return "+X" if v[0] > 0 else "-X"
    if ay >= az:
        return "+Y" if v[1] > 0 else "-Y"
    return "+Z" if v[2] > 0 else "-Z"


def sample_frames(frame_count: int) -> List[int]:
    """Frames 0, s, 2s, ... < F with s = (F + 63) // 64 (at most 64); [] for F = 0
    (the caller then samples the rest pose)."""
    if frame_count <= 0:
        return []
    step = (frame_count + MAX_SAMPLES - 1) // MAX_SAMPLES
    return list(range(0, frame_count, step))


def fk_world(parents: Sequence[int], rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """Raw FK: world positions [S, J, 3] from local rotations [S, J, 3, 3] and local
    translations [S, J, 3] (any units and axes; parents before children)."""
    rotations = np.asarray(rotations, np.float64)
    translations = np.asarray(translations, np.float64)
    S, J = translations.shape[:2]
    gpos = np.zeros((S, J, 3))
    grot = np.zeros((S, J, 3, 3))
    for j, p in enumerate(parents):
        if p < 0:
            gpos[:, j] = translations[:, j]
            grot[:, j] = rotations[:, j]
        else:
            gpos[:, j] = gpos[:, p] + np.einsum("sab,sb->sa", grot[:, p], translations[:, j])
            grot[:, j] = grot[:, p] @ rotations[:, j]
    return gpos


def rest_positions(parents: Sequence[int], offsets: np.ndarray) -> np.ndarray:
    p = np.zeros((len(parents), 3))
    for j, par in enumerate(parents):
        p[j] = offsets[j] + (p[par] if par >= 0 else 0.0)
    return p


def find_pelvis(parents: Sequence[int]) -> int:
    n = len(parents)
    if n == 0:
        return -1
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


def body_parts(parents: Sequence[int], pelvis: int):
    """(upper, other) joint index lists: the pelvis child subtree with the most
    joints (the first such on a tie) and the rest of the pelvis subtrees. Relies on
    the depth-first order (parents before children)."""
    n = len(parents)
    top = [-1] * n  # the pelvis child whose subtree holds j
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
    return up_idx, other


def vote_up(parents: Sequence[int], samples: np.ndarray):
    """(winner or None, votes {axis: n}, pelvis): the up vote over the samples."""
    pelvis = find_pelvis(parents)
    if pelvis < 0:
        return None, {}, pelvis
    up_idx, other = body_parts(parents, pelvis)
    votes = {a: 0 for a in AXIS_ORDER}
    if not up_idx or not other:
        return None, votes, pelvis
    # Sums divided by counts, as the C++ loop does (not np.mean's pairwise sums).
    v = samples[:, up_idx].sum(1) / len(up_idx) - samples[:, other].sum(1) / len(other)
    for s in range(v.shape[0]):
        a = snap_to_axis(v[s])
        if a is not None:
            votes[a] += 1
    best = None
    for a in AXIS_ORDER:
        if votes[a] > 0 and (best is None or votes[a] > votes[best]):
            best = a
    return best, votes, pelvis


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
    """Horizontal part of sum(left - right) over mirror-named pairs (first rule
    whose mirror name exists)."""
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
    """Sum over the two lowest leaves of the horizontal vector from the closest
    ancestor at least 2% of the height away horizontally."""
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


def infer_facing(names, parents, pos: np.ndarray, up: str, height: float) -> str:
    """The file axis the character looks along in the pose ``pos`` [J, 3], or
    "unknown"."""
    u = axis_vector(up)
    left = left_from_names(list(names), pos, u)
    if height > 0 and np.linalg.norm(left) > 1e-3 * height:
        f = snap_to_axis(np.cross(axis_vector(snap_to_axis(left)), u))
        return f or "unknown"
    f = forward_from_toes(parents, pos, u, height)
    if not np.linalg.norm(f) > 1e-9:
        return "unknown"
    a = snap_to_axis(f)
    if a is None or abs(axis_vector(a) @ u) > 0.5:
        return "unknown"
    return a


def frame_change(up: str, forward: str) -> np.ndarray:
    """The rotation taking the file's (up x forward, up, forward) to (+X, +Y, +Z)."""
    u, f = axis_vector(up), axis_vector(forward)
    l = np.cross(u, f)
    return np.stack([l, u, f], 0)  # rows: m @ l = +X, m @ u = +Y, m @ f = +Z


def infer_unit(height: float, pelvis_height: float):
    """(metres per unit, name), or (0.0, "normalised") when no unit fits (the caller
    scales the median height to 1.7 m). ``height`` and ``pelvis_height`` are upper
    deciles over the samples; ``pelvis_height`` < 0 means unknown."""
    for mpu, name in UNITS:
        h, p = height * mpu, pelvis_height * mpu
        if h < 1.25 or h > 2.6:
            continue
        if pelvis_height >= 0 and (p < 0.55 or p > 1.15):
            continue
        return mpu, name
    return 0.0, "normalised"


def order_statistic(values, num: int, den: int) -> float:
    """The element at index (n - 1) * num // den of the sorted values (no
    interpolation, as the C++): 1/2 is the lower median, 9/10 the upper decile."""
    v = np.sort(np.asarray(values, np.float64))
    return float(v[(len(v) - 1) * num // den])


def lower_median(values) -> float:
    return order_statistic(values, 1, 2)


def _pct(n: int, total: int) -> str:
    return f"{100 * n // total}%"  # rounded down, as the C++ message


def resolve(names, parents, samples, explicit_scale: float = 0.0, file_scale: float = 0.0,
            file_unit_name: str = "file", up: Optional[str] = None, forward: Optional[str] = None,
            frames: Optional[List[int]] = None) -> Resolved:
    """Works out (or takes) up, scale, the axis change and the facing of a clip
    from ``samples`` [S, J, 3]: world joints of its sampled frames in file units
    and axes (``frames``: their frame indices, for messages and the report).
    Raises ConventionError naming what could not be inferred."""
    samples = np.asarray(samples, dtype=np.float64)
    if samples.ndim == 2:
        samples = samples[None]
    parents = list(parents)
    if samples.shape[0] < 1 or samples.shape[1] != len(parents):
        raise ValueError(f"samples of shape {samples.shape} for {len(parents)} joints")
    frames = list(range(samples.shape[0])) if frames is None else list(frames)
    bad = ~np.isfinite(samples).all(axis=(1, 2))
    if bad.any():
        raise ConventionError(f"frame {frames[int(np.argmax(bad))]}: a joint position is not finite")
    if up is not None and up not in AXES:
        raise ValueError(f"unknown up axis {up!r}")
    if forward is not None and forward not in AXES:
        raise ValueError(f"unknown forward axis {forward!r}")
    if explicit_scale < 0 or not np.isfinite(explicit_scale):
        raise ValueError(f"scale must be > 0 (or 0 to infer), got {explicit_scale}")
    pelvis = find_pelvis(parents)
    votes: dict = {}
    if up is None:
        up, votes, _ = vote_up(parents, samples)
        if pelvis < 0:
            raise ConventionError("up axis cannot be inferred: no pelvis (no joint with two or more children "
                                  "below the root: a single chain or a single joint is not a human); give the up axis")
        total = sum(votes.values())
        if up is None or total == 0:
            raise ConventionError("up axis cannot be inferred: all joints are at one point in every sampled frame; "
                                  "give the up axis")
        if 10 * votes[up] < round(10 * UP_MIN_SHARE) * total:  # in integers: no rounding at exactly 60%
            ranked = sorted((a for a in AXIS_ORDER if votes[a] > 0), key=lambda a: -votes[a])  # stable: tie order kept
            second = ranked[1]
            raise ConventionError(
                f"up axis ambiguous: {up} in {_pct(votes[up], total)} and {second} in {_pct(votes[second], total)} "
                f"of {total} sampled frames (the figure is not upright in most frames); give the up axis")
    u = axis_vector(up)
    h = samples @ u  # [S, J]
    height = lower_median(h.max(1) - h.min(1))
    if forward is None:
        forward = DEFAULT_FORWARD[up]
    if abs(axis_vector(forward) @ u) > 0.5:
        raise ConventionError(f"up axis {up} and forward axis {forward} are not perpendicular")
    m = frame_change(up, forward)
    if explicit_scale > 0:
        scale, unit = float(explicit_scale), "explicit"
    elif file_scale > 0:
        scale, unit = float(file_scale), file_unit_name
    else:
        if not (height > 1e-9 and np.isfinite(height)):
            raise ConventionError(f"unit cannot be inferred: the figure's height along {up} is {height:.6g} "
                                  f"(degenerate); give the scale")
        ph = order_statistic(h[:, pelvis] - h.min(1), 9, 10) if pelvis >= 0 else -1.0
        scale, unit = infer_unit(order_statistic(h.max(1) - h.min(1), 9, 10), ph)
        if scale == 0.0:
            scale = NORMALISED_HEIGHT / height
    facing = infer_facing(names, parents, samples[0], up, height)
    return Resolved(scale, unit, up, forward, m, height, facing, pelvis, frames, votes)
