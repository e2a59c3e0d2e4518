"""Autoencoder metrics beyond reconstruction: the disentanglement protocol.

Paper protocol: 128 k-means pose clusters x 64 poses each, 32 k-means body-shape
clusters as the shapes. For a pose p (of its own subject) and two shapes a, b:
the pose re-expressed with shape a, p_a = rebuild(p, a), is encoded to z, decoded
under b, and compared with p_b = rebuild(p, b) (MPJPE over the 52 joints, cm).
A perfectly disentangled z carries no shape, so d_p(z(p_a), b) == p_b.

Scaled down honestly to the data: the test split has ~3k frames (not 128 x 64 =
8192), so the pose clusters are k = min(128, N // 64) with up to 64 poses each
(drawn without replacement within a cluster), and the captured subjects are few
(~15 distinct skeletons in all of shared/data), so the 32 shapes are k-means
centroids of the subjects' offsets under the core's offset augmentation (global
and per-bone scales, models.augment_offsets), each pose paired with 2 random
(a, b) shape pairs. The JSON reports the counts actually used.

``balanced``: the paper's counts instead, 128 clusters x 64 draws each, with replacement
in clusters of fewer than 64 poses. Every cluster then weighs the same, as in the paper,
but a rare pose is counted many times over (on the 3093-frame test split: 8192 draws of
2576 distinct poses), so it leans on the rarest poses harder than the paper's 8192
distinct ones would; eval reports it beside the scaled-down figure.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np
import torch

from . import models


def nearest(X: np.ndarray, C: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """Index of each row's nearest centre, |x - c|^2 = |x|^2 - 2 x.c + |c|^2 in chunks of rows
    (memory O(chunk * k), not O(N * k * dim): 14 GB for the 86k training poses and k = 128)."""
    cc = (C ** 2).sum(1)
    return np.concatenate([(cc[None] - 2.0 * X[i:i + chunk] @ C.T).argmin(1) for i in range(0, X.shape[0], chunk)])


def kmeans(X: np.ndarray, k: int, seed: int = 0, iters: int = 30) -> Tuple[np.ndarray, np.ndarray]:
    """(labels [N], centres [k, dim]) by Lloyd's algorithm with k-means++ init (deterministic)."""
    rng = np.random.default_rng(seed)
    N = X.shape[0]
    C = [X[rng.integers(N)]]
    d = ((X - C[0]) ** 2).sum(1)
    for _ in range(1, k):
        C.append(X[rng.choice(N, p=d / d.sum()) if d.sum() > 0 else rng.integers(N)])
        d = np.minimum(d, ((X - C[-1]) ** 2).sum(1))
    C = np.array(C)
    for _ in range(iters):
        lab = nearest(X, C)
        for j in range(k):
            if np.any(lab == j):
                C[j] = X[lab == j].mean(0)
    return lab, C


@torch.no_grad()
def disentanglement(core: models.Core, poses: np.ndarray, offsets: np.ndarray, seed: int = 0,
                    pose_clusters: int = 128, per_cluster: int = 64, shape_clusters: int = 32,
                    balanced: bool = False) -> dict:
    core.eval()
    N = poses.shape[0]
    k = int(max(1, min(pose_clusters, N if balanced else N // per_cluster)))
    lab, _ = kmeans(poses.reshape(N, -1).astype(np.float64), k, seed)
    rng = np.random.default_rng(seed + 1)
    sel = []
    for j in range(k):
        idx = np.flatnonzero(lab == j)
        if idx.size == 0:
            continue
        n = per_cluster if balanced else min(per_cluster, idx.size)
        sel.extend(rng.choice(idx, n, replace=n > idx.size).tolist())
    sel = np.array(sorted(sel))
    gen = torch.Generator().manual_seed(seed)
    subj = np.unique(offsets.reshape(N, -1).round(6), axis=0)
    o = torch.from_numpy(subj.astype(np.float32)).view(-1, 52, 3)
    o = o[torch.randint(0, o.shape[0], (4096,), generator=gen)]
    aug = models.augment_offsets(o, gen)
    aug = torch.where((torch.rand(4096, 1, 1, generator=gen) < 0.5), o * torch.empty(4096, 1, 1).uniform_(
        0.8, 1.25, generator=gen), aug)  # no batch-permutation kind needed: subjects are already mixed
    _, shapes = kmeans(aug.reshape(4096, -1).numpy().astype(np.float64), shape_clusters, seed)
    shapes = torch.from_numpy(shapes.astype(np.float32)).view(-1, 52, 3)
    P = torch.from_numpy(poses[sel])
    errs = []
    for rep in range(2):
        a = shapes[torch.randint(0, shapes.shape[0], (len(sel),), generator=gen)]
        b = shapes[torch.randint(0, shapes.shape[0], (len(sel),), generator=gen)]
        pa, pb = models.rebuild(P, a), models.rebuild(P, b)
        z, _ = core.encode(pa)
        errs.append((core.decode(z, b) - pb).norm(dim=-1).mean(-1))
    e = torch.cat(errs)
    core.train()
    return {"disentanglement_cm": float(e.mean() * 100), "disentanglement_protocol": {
        "pose_clusters": k, "poses": int(len(sel)), "distinct_poses": int(np.unique(sel).size),
        "shape_clusters": int(shapes.shape[0]), "subjects": int(subj.shape[0]), "pairs_per_pose": 2,
        "note": ("the paper's counts, drawn with replacement in small clusters" if balanced else
                 "scaled down to the test split") + " (see upe_train/evaluate.py)"}}


def update_results(old: dict, new: dict) -> dict:
    """``upe-train eval --update``: ``old`` eval JSON with what ``new`` measured replaced (per module
    under "topology", per pair under "retarget", the whole "ae" block); the rest is kept."""
    out = dict(old)
    for k, v in new.items():
        out[k] = {**old.get(k, {}), **v} if k in ("topology", "retarget") else v
    return out
