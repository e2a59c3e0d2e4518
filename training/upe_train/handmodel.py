"""Procedural hands: the 30 anchor finger joints from a captured wrist orientation
and sampled plausible finger poses, for skeletons without captured fingers (none
of the staged mocap has real finger capture; cgspeed says finger channels "should
be ignored").

Why procedural: the anchor must always have fingers so presets with fingers can
be trained; the poses only need to be plausible and varied, not captured.

Hand frame. In the source rest pose (zero rotations) the hand frame has columns
a = unit(hand_tip - wrist) (or elbow->wrist when the skeleton has no hand child),
t = the thumb direction (thumb joint - wrist, or +Z when absent) made orthogonal to
a, n = a x t for the left hand and t x a for the right (out of the palm). At frame
f the frame is G_wrist(f) @ [a t n], G = the wrist's world rotation: the hand follows
the captured wrist exactly. Finger positions = wrist + s * frame @ local, with s =
(subject forearm length / SMPL forearm length).

Finger pose: per finger (index, middle, ring, pinky) MCP flexion phi1, MCP spread
psi, PIP flexion phi2; per thumb opposition alpha and flexion beta (degrees).
Direction of a phalanx in hand coordinates (a, t, n): u = (cos psi, sin psi, 0),
d1 = cos(phi1) u + sin(phi1) n, d2 = cos(phi1+phi2) u + sin(phi1+phi2) n.
Poses are sampled as keyframes (one class + N(0, 8 deg) noise per angle) every
0.7-2 s, blended with a smoothstep, seeded per take and hand.
"""

from __future__ import annotations

from typing import Dict

import numpy as np

from . import anchor

# class: (phi1[4], phi2[4], psi[4], alpha, beta) for fingers in anchor.FINGERS order
# (index, middle, pinky, ring).
POSES = {
    "open": ((0, 0, 0, 0), (0, 0, 0, 0), (10, 2, -14, -5), 0, 0),
    "relaxed": ((20, 25, 35, 30), (30, 35, 40, 38), (5, 1, -7, -3), 25, 15),
    "fist": ((85, 85, 85, 85), (100, 100, 100, 100), (2, 0, -4, -2), 60, 50),
    "point": ((5, 85, 85, 85), (5, 100, 100, 100), (4, 0, -4, -2), 55, 40),
    "grasp": ((45, 45, 45, 45), (55, 55, 55, 55), (3, 1, -3, -1), 50, 20),
}
CLASSES = list(POSES)
NOISE_DEG = 8.0


def pose_vector(name: str) -> np.ndarray:
    """Flat angles [14] (degrees): phi1[4], phi2[4], psi[4], alpha, beta."""
    p1, p2, ps, a, b = POSES[name]
    return np.array(list(p1) + list(p2) + list(ps) + [a, b], dtype=np.float64)


def finger_local(angles_deg: np.ndarray) -> Dict[str, np.ndarray]:
    """Wrist-relative finger joint positions in hand coordinates for angles [..., 14]."""
    ang = np.deg2rad(angles_deg)
    rest = anchor.finger_rest_local()
    out = {}
    for i, f in enumerate(anchor.FINGERS):
        phi1, phi2, psi = ang[..., i], ang[..., 4 + i], ang[..., 8 + i]
        k = np.broadcast_to(rest[f + "1"], ang.shape[:-1] + (3,))
        u = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], -1)
        n = np.array([0.0, 0, 1])
        d1 = np.cos(phi1)[..., None] * u + np.sin(phi1)[..., None] * n
        d2 = np.cos(phi1 + phi2)[..., None] * u + np.sin(phi1 + phi2)[..., None] * n
        l1, l2 = anchor.PHALANX[f]
        out[f + "1"] = k
        out[f + "2"] = k + l1 * d1
        out[f + "3"] = out[f + "2"] + l2 * d2
    alpha, beta = ang[..., 12], ang[..., 13]
    d0, d1r = (np.array(d) / np.linalg.norm(d) for d in anchor.THUMB_DIRS)

    def oppose(v):  # rotate in the t-n plane toward the palm by alpha
        v = np.broadcast_to(v, ang.shape[:-1] + (3,))
        ca, sa = np.cos(alpha), np.sin(alpha)
        return np.stack([v[..., 0], v[..., 1] * ca - v[..., 2] * sa, v[..., 1] * sa + v[..., 2] * ca], -1)

    t0, t1 = oppose(d0), oppose(d1r)
    g = np.array([0.0, 0, 1]) - t1 * t1[..., 2:3]  # toward the palm, orthogonal to t1
    g /= np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-9)
    t1 = np.cos(beta)[..., None] * t1 + np.sin(beta)[..., None] * g
    c = np.broadcast_to(np.array(anchor.THUMB_CMC), ang.shape[:-1] + (3,))
    out["thumb1"] = c
    out["thumb2"] = c + anchor.THUMB_LEN[0] * t0
    out["thumb3"] = out["thumb2"] + anchor.THUMB_LEN[1] * t1
    return out


def sample_angles(frames: int, fps: float, rng: np.random.Generator) -> np.ndarray:
    """Angles [frames, 14]: keyframed random classes with noise, smoothstep-blended."""
    keys_t, keys = [0], []
    t = 0
    while t < frames:
        t += int(rng.uniform(0.7, 2.0) * fps)
        keys_t.append(t)
    for _ in keys_t:
        v = pose_vector(CLASSES[rng.integers(len(CLASSES))]) + rng.normal(0, NOISE_DEG, 14)
        v[:8] = np.clip(v[:8], -10, 110)
        v[12:] = np.clip(v[12:], -10, 80)
        keys.append(v)
    keys = np.array(keys)
    out = np.empty((frames, 14))
    for i in range(len(keys_t) - 1):
        a, b = keys_t[i], min(keys_t[i + 1], frames)
        if a >= frames:
            break
        s = (np.arange(a, b) - a) / max(keys_t[i + 1] - a, 1)
        s = s * s * (3 - 2 * s)
        out[a:b] = (1 - s[:, None]) * keys[i] + s[:, None] * keys[i + 1]
    return out


def rest_hand_frame(side: str, rest_pos: np.ndarray, wrist: int, elbow: int, tip: int, thumb: int) -> np.ndarray:
    """Columns a, t, n of the source skeleton's rest hand frame (see module doc)."""
    a = rest_pos[tip] - rest_pos[wrist] if tip >= 0 else rest_pos[wrist] - rest_pos[elbow]
    if np.linalg.norm(a) < 1e-6:
        a = rest_pos[wrist] - rest_pos[elbow]
    a = a / np.linalg.norm(a)
    t = rest_pos[thumb] - rest_pos[wrist] if thumb >= 0 else np.array([0.0, 0, 1])
    t = t - a * (a @ t)
    if np.linalg.norm(t) < 1e-6:
        t = np.array([0.0, 0, 1]) - a * a[2]
    t = t / np.linalg.norm(t)
    n = np.cross(a, t) if side == "left" else np.cross(t, a)
    return np.stack([a, t, n], 1)


def place_fingers(wrist_pos: np.ndarray, wrist_rot: np.ndarray, rest_frame: np.ndarray, scale: float,
                  angles: np.ndarray) -> np.ndarray:
    """Finger joint positions [F, 15, 3] in anchor order for one hand (index1..thumb3
    as anchor.NAMES lists them) from wrist world positions [F, 3], world rotations
    [F, 3, 3], the rest hand frame [3, 3], a size factor and angles [F, 14]."""
    local = finger_local(angles)
    frame = wrist_rot @ rest_frame  # [F, 3, 3]
    order = [n.split("_", 1)[1] for n in anchor.NAMES[22:37]]
    pts = np.stack([local[k] for k in order], 1)  # [F, 15, 3]
    return wrist_pos[:, None] + scale * np.einsum("fab,fkb->fka", frame, pts)
