"""Rotation helpers that match include/upe/rotation.hpp bit for bit in convention.

Why a module of its own: the neural IK emits 6D rotations that the C++ runtime
decodes, so the 6D layout and the Gram-Schmidt order must be defined once.

* Column vectors; R maps child space to parent space: x_p = R @ x_c.
* 6D = the first two COLUMNS of R, column 0 first: [R00, R10, R20, R01, R11, R21]
  (numpy: ``R[..., :, :2]`` transposed to ``[..., 2, 3]`` and flattened).
* 6D -> R: b1 = a1/|a1|; b2 = a2 - dot(b1, a2) b1; b2 /= |b2|; b3 = b1 x b2; R = [b1 b2 b3].
* Quaternions are (w, x, y, z).
"""

from __future__ import annotations

import numpy as np

_AXES = {"X": 0, "Y": 1, "Z": 2}


def axis_rotation(axis: str, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] about one coordinate axis (right-handed)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "Y":
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    elif axis == "Z":
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    else:
        raise ValueError(f"unknown axis {axis!r}")
    return np.stack([np.stack(row, -1) for row in m], -2)


def euler_to_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """BVH Euler channels -> matrices. ``order`` is the channel order as written in
    the file (e.g. "ZYX" for ``Zrotation Yrotation Xrotation``); the matrix is
    R = R_order[0] @ R_order[1] @ R_order[2] (the BVH convention: the first listed
    channel is the outermost rotation). angles_deg: [..., 3] in file order."""
    rad = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    r = axis_rotation(order[0], rad[..., 0])
    r = r @ axis_rotation(order[1], rad[..., 1])
    return r @ axis_rotation(order[2], rad[..., 2])


def matrix_to_6d(m: np.ndarray) -> np.ndarray:
    """[..., 3, 3] -> [..., 6] = [R00, R10, R20, R01, R11, R21]."""
    m = np.asarray(m)
    return np.swapaxes(m[..., :, :2], -1, -2).reshape(m.shape[:-2] + (6,))


def matrix_from_6d(r6: np.ndarray) -> np.ndarray:
    """[..., 6] -> [..., 3, 3] by Gram-Schmidt in rotation.hpp's order.
    Degenerate input gives the identity (as in C++)."""
    r6 = np.asarray(r6, dtype=np.float64)
    a1, a2 = r6[..., 0:3], r6[..., 3:6]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    ok1 = n1 > 1e-12
    b1 = a1 / np.where(ok1, n1, 1.0)
    b2 = a2 - np.sum(b1 * a2, -1, keepdims=True) * b1
    n2 = np.linalg.norm(b2, axis=-1, keepdims=True)
    ok2 = n2 > 1e-12
    b2 = b2 / np.where(ok2, n2, 1.0)
    b3 = np.cross(b1, b2)
    m = np.stack([b1, b2, b3], -1)  # columns
    ok = (ok1 & ok2)[..., 0]
    return np.where(ok[..., None, None], m, np.eye(3))


def matrix_from_6d_torch(r6):
    """Torch version of :func:`matrix_from_6d` (differentiable; no degenerate guard
    beyond a small epsilon, training never feeds exact zeros)."""
    import torch

    a1, a2 = r6[..., 0:3], r6[..., 3:6]
    b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    b2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = b2 / b2.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], -1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(w, x, y, z) [..., 4] -> [..., 3, 3], the formula of upe::quat_to_matrix."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """[..., 3, 3] -> unit (w, x, y, z) with w >= 0 (Shepperd, as upe::matrix_to_quat)."""
    m = np.asarray(m, dtype=np.float64)
    shp = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    q = np.empty((m.shape[0], 4))
    for i, r in enumerate(m):
        tr = r[0, 0] + r[1, 1] + r[2, 2]
        if tr > 0:
            s = np.sqrt(tr + 1.0) * 2
            q[i] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            q[i] = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif r[1, 1] > r[2, 2]:
            s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            q[i] = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        else:
            s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            q[i] = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q[q[:, 0] < 0] *= -1
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q.reshape(shp + (4,))


def matrix_to_quat_fast(m: np.ndarray) -> np.ndarray:
    """Vectorised matrix -> quaternion (w, x, y, z), w >= 0, for bulk data (resampling).
    Same branch rule as :func:`matrix_to_quat`."""
    m = np.asarray(m, dtype=np.float64)
    shp = m.shape[:-2]
    r = m.reshape(-1, 3, 3)
    m00, m11, m22 = r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]
    tr = m00 + m11 + m22
    q = np.zeros((r.shape[0], 4))
    c0 = tr > 0
    c1 = ~c0 & (m00 > m11) & (m00 > m22)
    c2 = ~c0 & ~c1 & (m11 > m22)
    c3 = ~c0 & ~c1 & ~c2
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.sqrt(np.maximum(tr + 1, 1e-30)) * 2
        q0 = np.stack([0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 1, 0] - r[:, 0, 1]) / s], -1)
        s = np.sqrt(np.maximum(1 + m00 - m11 - m22, 1e-30)) * 2
        q1 = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s, 0.25 * s, (r[:, 0, 1] + r[:, 1, 0]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s], -1)
        s = np.sqrt(np.maximum(1 + m11 - m00 - m22, 1e-30)) * 2
        q2 = np.stack([(r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 0, 1] + r[:, 1, 0]) / s, 0.25 * s, (r[:, 1, 2] + r[:, 2, 1]) / s], -1)
        s = np.sqrt(np.maximum(1 + m22 - m00 - m11, 1e-30)) * 2
        q3 = np.stack([(r[:, 1, 0] - r[:, 0, 1]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s, (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s], -1)
    q[c0], q[c1], q[c2], q[c3] = q0[c0], q1[c1], q2[c2], q3[c3]
    q[q[:, 0] < 0] *= -1
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q.reshape(shp + (4,))


def quat_nlerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Normalised lerp on the short arc; adequate between mocap frames (< 10 deg apart)."""
    d = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    q = (1 - t) * q0 + t * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def yaw_rotation(theta: np.ndarray) -> np.ndarray:
    """Rotation about +Y by theta (radians): takes +Z to (sin theta, 0, cos theta)."""
    return axis_rotation("Y", theta)


def min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking direction a to direction b ([..., 3] each), as matrices.
    Antiparallel vectors rotate by pi about an axis perpendicular to a."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    v = np.cross(a, b)
    c = np.sum(a * b, -1)
    out = np.empty(a.shape[:-1] + (3, 3))
    vx = np.zeros(a.shape[:-1] + (3, 3))
    vx[..., 0, 1], vx[..., 0, 2] = -v[..., 2], v[..., 1]
    vx[..., 1, 0], vx[..., 1, 2] = v[..., 2], -v[..., 0]
    vx[..., 2, 0], vx[..., 2, 1] = -v[..., 1], v[..., 0]
    k = 1.0 / np.maximum(1.0 + c, 1e-12)
    out[...] = np.eye(3) + vx + (vx @ vx) * k[..., None, None]
    anti = c < -1 + 1e-9
    if np.any(anti):
        aa = a[anti]
        perp = np.where(np.abs(aa[:, :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        ax = np.cross(aa, perp)
        ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
        out[anti] = 2 * ax[:, :, None] * ax[:, None, :] - np.eye(3)
    return out
