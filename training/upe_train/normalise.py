"""Pose normalisation, defined once (the C++ runtime re-implements exactly this).

Input: world joint positions P [T, J, 3] (metres, Y up, floor at y = 0), the root
joint index r and a left/right hip pair (l, rr). For the anchor r = 0 (pelvis),
l = 1 (left_hip), rr = 2 (right_hip).

Per frame t:
  a_t     = P[t, l] - P[t, rr]                      (hips' left-right axis)
  theta_t = atan2(-a_t.z, a_t.x)                     (yaw; 0 when |a_t.xz| < 1e-8)
            i.e. the rotation about +Y taking +Z to the facing f = (-a.z, 0, a.x)/|a.xz|
  Q[t, j] = R_y(-theta_t) (P[t, j] - P[t, r])        (the normalised pose)
So the root sits at the origin, the hips' axis is horizontal-aligned with +X (the
character's left) and the character faces +Z.

Root motion, kept apart, per frame t (all zero at t = 0):
  [dx, dz]  = xz of R_y(-theta_{t-1}) (P[t, r] - P[t-1, r])   (in the previous facing frame)
  dtheta    = theta_t - theta_{t-1} wrapped to (-pi, pi]
  h_t       = P[t, r].y                                        (root height above the floor)
stored as root_track[t] = (dx, dz, dtheta, h), plus start = (x_0, z_0, theta_0).
Rebuild: theta_t = theta_{t-1} + dtheta_t, xz_t = xz_{t-1} + (R_y(theta_{t-1}) (dx,0,dz)).xz,
P[t, j] = (x_t, h_t, z_t) + R_y(theta_t) Q[t, j].
"""

from __future__ import annotations

import numpy as np

from .rotations import yaw_rotation


def facing_yaw(P: np.ndarray, left: int, right: int) -> np.ndarray:
    a = P[..., left, :] - P[..., right, :]
    ax, az = a[..., 0], a[..., 2]
    ok = ax * ax + az * az > 1e-16
    return np.where(ok, np.arctan2(-az, ax), 0.0)


def wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, 2 * np.pi)  # (-pi, pi]


def normalise(P: np.ndarray, root: int = 0, left: int = 1, right: int = 2):
    """Returns (Q [T, J, 3], root_track [T, 4], start [3]); see the module doc."""
    P = np.asarray(P, dtype=np.float64)
    theta = facing_yaw(P, left, right)
    Rinv = yaw_rotation(-theta)  # [T, 3, 3]
    Q = np.einsum("tab,tjb->tja", Rinv, P - P[:, root : root + 1])
    track = np.zeros((P.shape[0], 4))
    d = P[1:, root] - P[:-1, root]
    dl = np.einsum("tab,tb->ta", Rinv[:-1], d)
    track[1:, 0], track[1:, 1] = dl[:, 0], dl[:, 2]
    track[1:, 2] = wrap(theta[1:] - theta[:-1])
    track[:, 3] = P[:, root, 1]
    start = np.array([P[0, root, 0], P[0, root, 2], theta[0]])
    return Q, track, start


def apply_frame(P: np.ndarray, theta: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Q for other joints (e.g. a source skeleton) in the frame of an anchor's
    normalisation: R_y(-theta_t) (P[t] - origin_t)."""
    return np.einsum("tab,tjb->tja", yaw_rotation(-theta), P - origin[:, None])


def denormalise(Q: np.ndarray, track: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Inverse of :func:`normalise`."""
    T = Q.shape[0]
    theta = np.empty(T)
    xz = np.empty((T, 2))
    theta[0], xz[0] = start[2], start[:2]
    for t in range(1, T):
        R = yaw_rotation(theta[t - 1])
        d = R @ np.array([track[t, 0], 0.0, track[t, 1]])
        xz[t] = xz[t - 1] + d[[0, 2]]
        theta[t] = theta[t - 1] + track[t, 2]
    root = np.stack([xz[:, 0], track[:, 3], xz[:, 1]], -1)
    return root[:, None] + np.einsum("tab,tjb->tja", yaw_rotation(theta), Q)
