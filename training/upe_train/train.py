"""Training loops. ``train_core``: the anchor autoencoder with
L = L_rec + lambda_o L_o + lambda_aug L_aug (squared errors in metres^2, mean over
joints and coordinates):
  L_rec = |d_p(z, d_o(z_o)) - pose|^2
  L_o   = |d_o(z_o) - offsets|^2
  L_aug = |d_p(z, o') - rebuild(pose, o')|^2, o' = augment_offsets(offsets)
plus, with lambda_dis > 0, the disentanglement term on poses of *unseen* shapes:
  L_dis = |d_p(e_z(rebuild(pose, a)), o') - rebuild(pose, o')|^2, a = augment_offsets(offsets)
(L_aug alone only ever encodes the captured subjects' shapes, so the encoder leaks shape
into z for any other body: the evaluation protocol encodes exactly such poses).
Seeded and deterministic on CPU (one thread, deterministic algorithms).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
import torch

from . import evaluate, models


@dataclass
class CoreConfig:
    steps: int = 20000
    batch: int = 256
    lr: float = 1e-3
    lambda_o: float = 1.0
    lambda_aug: float = 1.0
    lambda_dis: float = 0.0
    seed: int = 0
    device: str = "cpu"
    width: int = 768
    log_every: int = 50
    seconds: float = 0.0  # > 0: wall-clock budget; cosine lr over elapsed time, stop at the budget
    checkpoint: str = ""  # saved every checkpoint_every steps and at the end
    checkpoint_every: int = 1000
    # > 0: half of each batch is drawn cluster-uniformly from this many k-means pose clusters. The
    # disentanglement protocol weighs every pose cluster the same, so rare poses (small clusters)
    # count far more there than in uniform sampling; the other half keeps the common poses.
    balance_clusters: int = 0


@dataclass
class History:
    loss: List[float] = field(default_factory=list)
    rec: List[float] = field(default_factory=list)
    seconds: float = 0.0
    steps: int = 0


def seed_everything(seed: int, device: str = "cpu") -> torch.Generator:
    """Seeds torch and numpy, turns on deterministic algorithms; returns the CPU generator that
    draws every batch and augmentation. On CUDA: cuBLAS is only deterministic with a fixed workspace
    (CUBLAS_WORKSPACE_CONFIG, read when its first handle is made, hence set here before any CUDA work),
    and an op with no deterministic CUDA kernel warns instead of stopping the run."""
    on_cuda = torch.device(device).type == "cuda"
    if on_cuda:
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.cuda.manual_seed_all(seed)
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    torch.use_deterministic_algorithms(True, warn_only=on_cuda)
    g = torch.Generator()
    g.manual_seed(seed)
    return g


def core_losses(model: models.Core, pose, off, gen, with_dis: bool = False):
    """(L_rec, L_o, L_aug, L_dis); L_dis is 0 unless ``with_dis``."""
    rec, off_hat, z, _ = model(pose)
    l_rec = ((rec - pose) ** 2).mean()
    l_o = ((off_hat - off) ** 2).mean()
    o2 = models.augment_offsets(off.cpu(), gen).to(pose.device)
    target = models.rebuild(pose, o2)
    l_aug = ((model.decode(z, o2) - target) ** 2).mean()
    l_dis = torch.zeros((), device=pose.device)
    if with_dis:
        oa = models.augment_offsets(off.cpu(), gen).to(pose.device)
        za, _ = model.encode(models.rebuild(pose, oa))
        l_dis = ((model.decode(za, o2) - target) ** 2).mean()
    return l_rec, l_o, l_aug, l_dis


def core_stats(poses: np.ndarray, offsets: np.ndarray, gen: torch.Generator):
    """(pose_mean, pose_std, offset_mean, offset_std) [156] each; offset stats over
    augmented offsets (what d_p sees in L_aug); stds floored at 1 mm."""
    P = poses.reshape(len(poses), -1)
    idx = torch.randint(0, len(offsets), (min(len(offsets), 8192),), generator=gen)
    O = torch.from_numpy(np.ascontiguousarray(offsets[idx.numpy()]))
    O = torch.cat([O, models.augment_offsets(O, gen)]).reshape(len(O) * 2, -1).numpy()
    return P.mean(0), models.floor_std(P.std(0)), O.mean(0), models.floor_std(O.std(0))


def batch_sampler(poses: np.ndarray, batch: int, clusters: int, gen: torch.Generator, seed: int):
    """A function drawing one batch of indices: uniform, or (clusters > 0) half uniform and half
    a uniformly chosen cluster, then a uniformly chosen pose in it."""
    N = poses.shape[0]
    B = min(batch, N)
    if clusters <= 0:
        return lambda: torch.randint(0, N, (B,), generator=gen)
    lab, _ = evaluate.kmeans(poses.reshape(N, -1).astype(np.float64), min(clusters, N), seed)
    members = [torch.from_numpy(np.flatnonzero(lab == j)) for j in np.unique(lab)]
    sizes = torch.tensor([len(m) for m in members], dtype=torch.float64)
    flat = torch.cat(members)
    start = torch.cumsum(sizes, 0) - sizes
    half = B // 2

    def draw():
        c = torch.randint(0, len(members), (half,), generator=gen)
        within = (torch.rand(half, generator=gen, dtype=torch.float64) * sizes[c]).long()
        rare = flat[(start[c] + within).long()]
        return torch.cat([torch.randint(0, N, (B - half,), generator=gen), rare])

    return draw


def save_core(model: models.Core, path: str, extra: Optional[dict] = None):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}  # loads on any machine
    torch.save({"state": state, "width": model.encoder.layers[0].out_features, **(extra or {})},
               path + ".tmp")
    os.replace(path + ".tmp", path)


def train_core(poses: np.ndarray, offsets: np.ndarray, cfg: CoreConfig, progress: bool = True,
               model: Optional[models.Core] = None):
    """Trains (or continues) a Core on poses/offsets [N, 52, 3] on ``cfg.device`` (batches drawn on the
    CPU and moved); returns (model on the CPU, History)."""
    gen = seed_everything(cfg.seed, cfg.device)
    if model is None:
        model = models.Core(width=cfg.width)
        model.set_stats(*core_stats(poses, offsets, gen))
    model.to(cfg.device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    P = torch.from_numpy(poses)
    O = torch.from_numpy(offsets)
    hist = History()
    t0 = time.time()
    steps = cfg.steps
    sched = None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="core", dynamic_ncols=True)
    draw = batch_sampler(poses, cfg.batch, cfg.balance_clusters, gen, cfg.seed)
    step = 0
    timed = cfg.seconds > 0
    if not timed:
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1), eta_min=cfg.lr * 0.05)
    elif bar is not None:
        bar.total = None
    while (time.time() - t0 < cfg.seconds) if timed else (step < steps):
        if timed:
            frac = min(1.0, (time.time() - t0) / cfg.seconds)
            for gr in opt.param_groups:
                gr["lr"] = cfg.lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * frac)))
        idx = draw()
        pose, off = P[idx].to(cfg.device), O[idx].to(cfg.device)
        l_rec, l_o, l_aug, l_dis = core_losses(model, pose, off, gen, cfg.lambda_dis > 0)
        loss = l_rec + cfg.lambda_o * l_o + cfg.lambda_aug * l_aug + cfg.lambda_dis * l_dis
        opt.zero_grad()
        loss.backward()
        opt.step()
        if sched is not None:
            sched.step()
        hist.loss.append(float(loss))
        hist.rec.append(float(l_rec))
        step += 1
        if bar is not None:
            bar.update(1)
            if step % cfg.log_every == 0:
                bar.set_postfix(loss=f"{float(loss):.2e}", rec_cm=f"{float(l_rec) ** 0.5 * 100:.2f}")
        if cfg.checkpoint and step % cfg.checkpoint_every == 0:
            save_core(model, cfg.checkpoint, {"step": step})
    if bar is not None:
        bar.close()
    if cfg.checkpoint:
        save_core(model, cfg.checkpoint, {"step": step})
    hist.seconds = time.time() - t0
    hist.steps = step
    return model.cpu(), hist


@torch.no_grad()
def eval_core(model: models.Core, poses: np.ndarray, batch: int = 4096, device: str = "cpu") -> dict:
    """Reconstruction MPJPE (cm) over all 52 joints (disentanglement: evaluate.py), computed on ``device``;
    the model is back on the CPU afterwards."""
    model.to(device)
    model.eval()
    errs = []
    for i in range(0, poses.shape[0], batch):
        p = torch.from_numpy(poses[i : i + batch]).to(device)
        rec = model(p)[0]
        errs.append((rec - p).norm(dim=-1).mean(-1).cpu().numpy())
    e = np.concatenate(errs) if errs else np.zeros(0)
    model.train()
    model.cpu()
    return {"reconstruction_cm": float(e.mean() * 100) if e.size else float("nan"), "frames": int(e.size)}
