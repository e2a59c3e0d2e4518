"""Anchor-pose datasets from every BVH take in shared/data, the deterministic
split by take, the split manifest, and left-right mirroring.

Why a table (SUBSETS): the data README documents per-subset facts that a reader
cannot infer (duplicates, true frame rates, a rescaled subset); they live here,
once, with the reason next to each.

Split rule (deterministic, by take group): takes that are the same performance
(salsa partners of one take) share a group. Per convention, groups are ordered by
sha1(group key); held-out groups are drawn in that order from those no longer than
the convention's median group (so one long take is never the whole training set):
n >= 2 groups -> 1 test group (+10% more for n >= 20); n >= 4 -> 1 validation group.
Everything else is train.

A take is read with the up axis that the takes of its directory agree on
(``load_bvh``): the rule in docs/CONVENTIONS.md reads the animation, and a take
that is not upright in most frames (lying down half the clip) has no up of its
own, while one that is never upright (crawling throughout) looks like an upright
figure in a turned world. Such takes are read with the directory's up axis and
unit, with a warning.
"""

from __future__ import annotations

import collections
import glob
import hashlib
import json
import logging
import os
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from . import anchor, bvh, conventions, mapping, normalise

log = logging.getLogger(__name__)

DATA_ROOT = os.environ.get("UPE_DATA", os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data"))
FPS = 30.0


def _salsa_acrnn(name: str) -> str:  # acRNN 01-07 = CMU 60_0N (lead), 16-22 = 61_0(N-15) (follow)
    n = int(name)
    return f"cmu_salsa_{(n if n < 16 else n - 15):02d}"


# subset dir, convention hint, source fps override, scale override (m/unit), take-group function, skip
SUBSETS = [
    dict(dir="cmu_mocap/mb_friendly_2010", group=lambda n: {"walk_trial_unidentified": "cmu_02_01"}.get(n, "cmu_" + n)),
    # scaled_* are the same takes rescaled (and scaled_131_03 has a different tail): skip them.
    dict(dir="cmu_mocap/max_friendly", skip=lambda n: n.startswith("scaled_"), group=lambda n: "cmu_" + n),
    # Salsa (CMU subjects 60/61): the acRNN readme says 60 fps although the header says
    # 120; at 120 the feet oscillate at ~2 Hz (walking in this data: 1.05 Hz), so we
    # follow the readme, for beemsoft's salsa too (same subjects, same cgspeed conversion).
    dict(dir="cmu_mocap/daz_friendly_acrnn/salsa", fps=60.0, group=_salsa_acrnn),
    # Martial arts: a low stance most of the time, so the median animated height
    # (1.30 m) fits no unit and would be "normalised"; the files are Daz cm.
    dict(dir="cmu_mocap/daz_friendly_acrnn/martial", scale=0.01, group=lambda n: "cmu_135_acrnn_" + n),
    dict(dir="cmu_mocap/daz_friendly_acrnn/indian", group=lambda n: "acrnn_indian_" + n),
    # beemsoft multiplied every length by 1/128 of Daz centimetres: 1 unit = 1.28 m.
    dict(dir="cmu_mocap/daz_friendly_salsa_beemsoft", fps=60.0, scale=1.28,
         group=lambda n: "cmu_salsa_" + n.split("_")[1]),
    dict(dir="cmu_mocap/daz_friendly_eunhoj", group=lambda n: "cmu_" + n),
    # cm (data README); jump-across's median height fits no unit.
    dict(dir="cmu_mocap/m21_reduced_60fps", scale=0.01, skip=lambda n: n == "t_rest_template",
         group=lambda n: "m21_" + n),
    # FAIR: one actor but wave_hello's header is scaled differently; the unit is
    # inferred ("normalised" to 1.7 m), which makes the actor the same size in all four.
    dict(dir="fair_animated_drawings/fair1", group=lambda n: "fair_" + n),
]


@dataclass
class Take:
    path: str
    name: str
    group: str
    convention: str
    source_fps: float
    scale: float


def list_takes(root: str = DATA_ROOT) -> List[Take]:
    out = []
    for s in SUBSETS:
        for p in sorted(glob.glob(os.path.join(root, s["dir"], "*.bvh"))):
            n = os.path.splitext(os.path.basename(p))[0]
            if s.get("skip", lambda _: False)(n):
                continue
            rel = os.path.relpath(p, root)
            out.append(Take(rel, n, s["group"](n), "", s.get("fps", 0.0), s.get("scale", 0.0)))
    return out


def load_take(t: Take, root: str = DATA_ROOT) -> bvh.Motion:
    return load_bvh(os.path.join(root, t.path), fps=FPS, scale=t.scale, source_fps=t.source_fps or None)


_DIRECTORY_CONVENTIONS: Dict[str, Tuple[Optional[str], float, str]] = {}


def directory_convention(directory: str) -> Tuple[Optional[str], float, str]:
    """(up, scale, summary) that the BVH takes of a directory agree on: the up axis
    most of the takes whose conventions can be inferred have, and its unit when
    most of those have the same named unit (scale 0 otherwise: infer it). up is
    None when no axis has a majority. Cached per directory."""
    key = os.path.realpath(directory)
    if key not in _DIRECTORY_CONVENTIONS:
        found = []
        paths = sorted(glob.glob(os.path.join(key, "*.bvh")))
        for p in paths:
            try:
                r = bvh.resolve(bvh.read(p))
            except ValueError:
                continue
            found.append((r.source_up, r.unit_name, r.scale))
        up, scale, summary = None, 0.0, f"no take of {len(paths)} in {directory} has inferable conventions"
        if found:
            a, n = collections.Counter(f[0] for f in found).most_common(1)[0]
            summary = f"{n} of {len(found)} takes with inferable conventions in {directory} are {a} up"
            if 2 * n > len(found):
                up = a
                units = collections.Counter((f[1], f[2]) for f in found if f[0] == a)
                (unit, mpu), k = units.most_common(1)[0]
                if unit in dict((nm, m) for m, nm in conventions.UNITS) and 2 * k > n:
                    scale = mpu
                    summary += f", {k} in {unit}"
        _DIRECTORY_CONVENTIONS[key] = (up, scale, summary)
    return _DIRECTORY_CONVENTIONS[key]


def load_bvh(path: str, fps: Optional[float] = FPS, scale: float = 0.0, source_fps: Optional[float] = None,
             up: Optional[str] = None) -> bvh.Motion:
    """bvh.load for the training pipeline. Unless ``up`` is given, a take whose up
    axis cannot be inferred (conventions.ConventionError) or differs from the one
    most takes of its directory have is read with the directory's up axis and
    unit (unless ``scale`` is given: a lying figure's height says nothing about
    the unit), with a warning."""
    if up is not None:
        return bvh.load(path, fps=fps, scale=scale, source_fps=source_fps, up=up)
    try:
        m = bvh.load(path, fps=fps, scale=scale, source_fps=source_fps)
        why = None
    except conventions.ConventionError as e:
        m, why = None, str(e)
    d_up, d_scale, summary = directory_convention(os.path.dirname(path))
    if m is not None and (d_up is None or m.resolved.source_up == d_up):
        return m
    if d_up is None:
        raise conventions.ConventionError(f"{path}: {why}; and {summary}")
    if why is None:
        why = f"its frames say {m.resolved.source_up} up"
    log.warning("%s: %s; read with %s up%s (%s)", path, why, d_up,
                "" if scale or not d_scale else f", {d_scale:g} m per unit", summary)
    return bvh.load(path, fps=fps, scale=scale or d_scale, source_fps=source_fps, up=d_up)


def assign_splits(groups: Dict[str, Dict]) -> Dict[str, str]:
    """groups: key -> {"convention", "frames"}; returns key -> train/val/test (module doc)."""
    out = {}
    by_conv: Dict[str, List[str]] = {}
    for k, g in groups.items():
        by_conv.setdefault(g["convention"], []).append(k)
    for conv, keys in by_conv.items():
        keys = sorted(keys, key=lambda k: hashlib.sha1(k.encode()).hexdigest())
        med = float(np.median([groups[k]["frames"] for k in keys]))
        cand = [k for k in keys if groups[k]["frames"] <= med]
        n = len(keys)
        n_test = (1 + (n // 10 if n >= 20 else 0)) if n >= 2 else 0
        n_val = 1 if n >= 4 else 0
        for k in keys:
            out[k] = "train"
        for k in cand[:n_test]:
            out[k] = "test"
        for k in cand[n_test : n_test + n_val]:
            out[k] = "val"
    return out


def build(root: str = DATA_ROOT, cache: Optional[str] = None, progress: bool = True) -> Dict:
    """Loads every take, maps it to the anchor and normalises it. Returns a dict of
    per-take arrays plus the split. Cached as an .npz when ``cache`` is given."""
    if cache and os.path.exists(cache):
        with np.load(cache, allow_pickle=True) as z:
            return z["data"].item()
    takes = list_takes(root)
    it = takes
    if progress:
        from tqdm import tqdm

        it = tqdm(takes, desc="takes", leave=False)
    clips = []
    for t in it:
        m = load_take(t, root)
        c = mapping.to_anchor(m, mapping.seed_of(t.group + "/" + t.name))
        t.convention = c.convention
        Q, track, start = normalise.normalise(c.positions)
        theta = normalise.facing_yaw(c.positions, 1, 2)
        src = normalise.apply_frame(c.source_positions, theta, c.positions[:, 0])
        clips.append(dict(path=t.path, name=t.name, group=t.group, convention=c.convention,
                          frames=int(Q.shape[0]), pose=Q.astype(np.float32), track=track.astype(np.float32),
                          start=start, offsets=c.offsets.astype(np.float32), source=src.astype(np.float32),
                          source_names=list(m.skeleton.names), source_parents=list(m.skeleton.parents),
                          source_offsets=m.skeleton.offsets.astype(np.float32),
                          unit=m.resolved.unit_name, scale=m.resolved.scale, up=m.resolved.source_up))
    groups: Dict[str, Dict] = {}
    for c in clips:
        g = groups.setdefault(c["group"], {"convention": c["convention"], "frames": 0})
        g["frames"] += c["frames"]
    split = assign_splits(groups)
    for c in clips:
        c["split"] = split[c["group"]]
    data = {"fps": FPS, "clips": clips}
    if cache:
        os.makedirs(os.path.dirname(os.path.abspath(cache)), exist_ok=True)
        np.savez(cache, data=np.array(data, dtype=object))
    return data


def manifest(data: Dict) -> Dict:
    """The split manifest: files, frames and minutes per split and per convention."""
    out = {"fps": data["fps"], "rule": "see upe_train/dataset.py module docstring", "splits": {}}
    for s in ("train", "val", "test"):
        cl = [c for c in data["clips"] if c["split"] == s]
        per = {}
        for c in cl:
            p = per.setdefault(c["convention"], {"files": 0, "frames": 0})
            p["files"] += 1
            p["frames"] += c["frames"]
        for p in per.values():
            p["minutes"] = round(p["frames"] / data["fps"] / 60, 3)
        out["splits"][s] = {
            "files": sorted(c["path"] for c in cl),
            "frames": sum(c["frames"] for c in cl),
            "minutes": round(sum(c["frames"] for c in cl) / data["fps"] / 60, 3),
            "per_convention": dict(sorted(per.items())),
        }
    return out


def write_manifest(data: Dict, path: str) -> Dict:
    m = manifest(data)
    with open(path, "w") as fh:
        json.dump(m, fh, indent=1, sort_keys=True)
        fh.write("\n")
    return m


def mirror_pose(Q: np.ndarray) -> np.ndarray:
    """Left-right mirror of normalised anchor poses [..., 52, 3]: x -> -x, sides swapped.
    A canonical pose stays canonical (facing +Z, left hip on +X)."""
    M = Q[..., anchor.MIRROR, :].copy()
    M[..., 0] *= -1
    return M


def mirror_track(track: np.ndarray) -> np.ndarray:
    """Mirrored root track (dx, dz, dtheta, h): dx and dtheta change sign."""
    t = track.copy()
    t[..., 0] *= -1
    t[..., 2] *= -1
    return t


def mirror_offsets(o: np.ndarray) -> np.ndarray:
    m = o[..., anchor.MIRROR, :].copy()
    m[..., 0] *= -1
    return m


def split_arrays(data: Dict, split: str, mirror: bool = False):
    """(poses [N, 52, 3], offsets [N, 52, 3]) float32 for one split; mirrored copies
    appended when ``mirror``."""
    P, O = [], []
    for c in data["clips"]:
        if c["split"] != split:
            continue
        P.append(c["pose"])
        O.append(np.broadcast_to(c["offsets"], c["pose"].shape))
        if mirror:
            P.append(mirror_pose(c["pose"]))
            O.append(np.broadcast_to(mirror_offsets(c["offsets"]), c["pose"].shape))
    if not P:
        return np.zeros((0, 52, 3), np.float32), np.zeros((0, 52, 3), np.float32)
    return np.concatenate(P).astype(np.float32), np.concatenate(O).astype(np.float32)
