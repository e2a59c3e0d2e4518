"""Source motion -> anchor motion: body by the fixed correspondence matrix
(anchor.body_weights), fingers by the procedural hand model (handmodel).

Why separate: the same mapping builds training data and, later, the ground truth
for per-skeleton modules f/g; it is deterministic given (motion, seed).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from . import anchor, bvh, handmodel


@dataclass
class AnchorClip:
    positions: np.ndarray  # [F, 52, 3] world, metres
    source_positions: np.ndarray  # [F, Js, 3] world (all joints incl. end sites)
    offsets: np.ndarray  # [52, 3] subject offsets (anchor.subject_offsets)
    convention: str
    weights: np.ndarray  # [22, Js]


def seed_of(key: str) -> int:
    """Stable 32-bit seed from a string (crc32), so hands do not depend on file order."""
    return zlib.crc32(key.encode("utf-8")) & 0xFFFFFFFF


def to_anchor(motion: bvh.Motion, seed: int, fixed_pose: str = "") -> AnchorClip:
    """Anchor positions for every frame. ``fixed_pose`` (a handmodel class) replaces
    the sampled finger poses (tests and rest offsets use "open")."""
    sk = motion.skeleton
    conv = anchor.identify(sk.names)
    rest, _ = bvh.fk(motion, rest=True)
    rest = rest[0]
    W = anchor.body_weights(sk.names, sk.parents, rest, conv)
    pos, grot = bvh.fk(motion)
    F = pos.shape[0]
    out = np.zeros((F, anchor.J, 3))
    out[:, : anchor.BODY] = np.einsum("ik,fkc->fic", W, pos)
    rng = np.random.default_rng(seed)
    for side, first in (("left", 22), ("right", 37)):
        w = anchor.source_joint(sk.names, conv, side, "wrist")
        e = anchor.source_joint(sk.names, conv, side, "elbow")
        tip = anchor.source_joint(sk.names, conv, side, "hand_tip")
        th = anchor.source_joint(sk.names, conv, side, "thumb")
        frame = handmodel.rest_hand_frame(side, rest, w, e, tip, th)
        forearm = np.median(np.linalg.norm(out[:, anchor.IDX[f"{side}_wrist"]] - out[:, anchor.IDX[f"{side}_elbow"]], axis=-1))
        scale = forearm / anchor.SMPL_FOREARM
        if fixed_pose:
            ang = np.broadcast_to(handmodel.pose_vector(fixed_pose), (F, 14))
        else:
            ang = handmodel.sample_angles(F, motion.fps, rng)
        out[:, first : first + 15] = handmodel.place_fingers(out[:, anchor.IDX[f"{side}_wrist"]], grot[:, w], frame,
                                                             scale, ang)
    # Subject offsets: body lengths from the clip, finger lengths from the open hand.
    offs = anchor.subject_offsets(out)
    for side in ("left", "right"):
        wr = anchor.IDX[f"{side}_wrist"]
        s = np.median(np.linalg.norm(out[:, wr] - out[:, anchor.IDX[f"{side}_elbow"]], axis=-1)) / anchor.SMPL_FOREARM
        for j in range(22, 52):
            if anchor.NAMES[j].startswith(side):
                offs[j] = s * anchor.REST_OFFSETS[j]
    return AnchorClip(out, pos, offs, conv, W)
