"""Presets: three joint subsets of the anchor, each with an MLP ``f`` to the full
52-joint anchor, so a skeleton never seen in training is encoded with no training
at all (map its joints to the subset by name, then run the preset).

Subsets (anchor joint names, in anchor order):
  ``body``         the 22 body joints (no fingers)
  ``thumb_index``  body + thumb1-3 and index1-3 of both hands (34)
  ``five_fingers`` all 52 joints
Pseudo-hip (input side only): with the subset's world positions, m = midpoint of
left_hip and right_hip, u = unit(left_hip - right_hip), w = |left_shoulder -
right_shoulder|; the hips are replaced by m +- (w/2) u (direction kept, width =
shoulder width) and the pelvis by m. Then the usual normalisation (normalise.py)
with root = pelvis (= m) and the pseudo hips; the input is those joints flattened.
The output is the anchor pose in the anchor's own normalisation (pelvis origin),
the same frame up to the pelvis offset, which f learns. (Why: skeletons disagree
on where the hip joints sit; the shoulder width is a robust body-scale proxy.)

Training: anchor poses of the train split, re-proportioned (models.rebuild) with
bone-length variation (global x[0.85, 1.2], per bone x[0.85, 1.15]) and Gaussian
input noise (sigma 1 cm per coordinate) on the pseudo-hip input.
"""

from __future__ import annotations

import time
from typing import Dict, List

import numpy as np
import torch

from . import anchor, models

SUBSETS: Dict[str, List[str]] = {
    "body": anchor.NAMES[: anchor.BODY],
    "thumb_index": anchor.NAMES[: anchor.BODY] + [n for n in anchor.NAMES[anchor.BODY:] if "thumb" in n or "index" in n],
    "five_fingers": list(anchor.NAMES),
}
L, R, LS, RS, P = (anchor.IDX[n] for n in ("left_hip", "right_hip", "left_shoulder", "right_shoulder", "pelvis"))


def pseudo_hip(X: torch.Tensor, names: List[str]) -> torch.Tensor:
    """X [B, n, 3] world (or normalised) subset joints -> normalised preset input [B, n, 3]."""
    ix = {k: names.index(anchor.NAMES[k]) for k in (L, R, LS, RS, P)}
    l, r = X[:, ix[L]], X[:, ix[R]]
    m = 0.5 * (l + r)
    u = l - r
    u = u / u.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    w = (X[:, ix[LS]] - X[:, ix[RS]]).norm(dim=-1, keepdim=True)
    X = X.clone()
    X[:, ix[L]], X[:, ix[R]], X[:, ix[P]] = m + 0.5 * w * u, m - 0.5 * w * u, m
    a = X[:, ix[L]] - X[:, ix[R]]
    th = torch.atan2(-a[:, 2], a[:, 0])
    c, s = torch.cos(-th), torch.sin(-th)
    Ry = torch.zeros(X.shape[0], 3, 3)
    Ry[:, 0, 0], Ry[:, 0, 2], Ry[:, 1, 1], Ry[:, 2, 0], Ry[:, 2, 2] = c, s, 1, -s, c
    return torch.einsum("bij,bnj->bni", Ry, X - m[:, None])


class Preset(torch.nn.Module):
    def __init__(self, name: str, width: int = 512):
        super().__init__()
        self.name, self.names = name, SUBSETS[name]
        self.idx = [anchor.IDX[n] for n in self.names]
        n3 = len(self.names) * 3
        self.f = models.MLP([n3, width, width, models.POSE])
        for k, d in (("i_mean", n3), ("i_std", n3), ("a_mean", models.POSE), ("a_std", models.POSE)):
            self.register_buffer(k, torch.zeros(d) if k.endswith("mean") else torch.ones(d))

    def forward(self, x):  # x: normalised preset input [B, n, 3] -> anchor [B, 52, 3]
        return (self.f((x.flatten(1) - self.i_mean) / self.i_std) * self.a_std + self.a_mean).view(-1, anchor.J, 3)

    def norms(self):
        return {"f.input_mean": self.i_mean.numpy(), "f.input_std": self.i_std.numpy(),
                "f.output_mean": self.a_mean.numpy(), "f.output_std": self.a_std.numpy()}


def _batch(P, O, idx, gen, preset, noise=0.01):
    pose, off = P[idx], O[idx]
    g = torch.empty(len(idx), 1, 1).uniform_(0.85, 1.2, generator=gen)
    pb = torch.empty(len(idx), anchor.J, 1).uniform_(0.85, 1.15, generator=gen)
    pb = 0.5 * (pb + pb[:, models._MIRROR_PAIRS])
    tgt = models.rebuild(pose, off * g * pb)
    x = pseudo_hip(tgt[:, preset.idx], preset.names)
    return x + noise * torch.randn(x.shape, generator=gen), tgt


def train_preset(name: str, poses: np.ndarray, offsets: np.ndarray, core: models.Core, seconds: float = 60,
                 steps: int = 0, seed: int = 0, batch: int = 256, lr: float = 1e-3, width: int = 512,
                 progress: bool = True, device: str = "cpu"):
    """The preset's f on ``device`` (batches drawn on the CPU and moved, as in train_topology); returns
    (preset on the CPU, history)."""
    from .train import seed_everything

    gen = seed_everything(seed, device)
    m = Preset(name, width)
    P, O = torch.from_numpy(poses), torch.from_numpy(offsets)
    x, _ = _batch(P, O, torch.randint(0, len(P), (4096,), generator=gen), gen, m)
    m.i_mean.copy_(x.flatten(1).mean(0))
    m.i_std.copy_(torch.from_numpy(models.floor_std(x.flatten(1).std(0).numpy())))
    m.a_mean.copy_(core.pose_mean)
    m.a_std.copy_(core.pose_std)
    dev = torch.device(device)
    m.to(dev)
    opt = torch.optim.Adam(m.f.parameters(), lr=lr)
    t0, step, hist = time.time(), 0, []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(desc=f"preset {name}", dynamic_ncols=True)
    while (step < steps) if steps else (time.time() - t0 < seconds):
        frac = step / steps if steps else (time.time() - t0) / seconds
        for gr in opt.param_groups:
            gr["lr"] = lr * (0.03 + 0.97 * 0.5 * (1 + np.cos(np.pi * min(frac, 1.0))))
        x, tgt = _batch(P, O, torch.randint(0, len(P), (batch,), generator=gen), gen, m)
        loss = 1e4 * ((m(x.to(dev)) - tgt.to(dev)) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        hist.append(float(loss))
        step += 1
        if bar is not None:
            bar.update(1)
            if step % 50 == 0:
                bar.set_postfix(loss=f"{hist[-1]:.3f}")
    if bar is not None:
        bar.close()
    return m.cpu(), {"loss": hist, "steps": step, "seconds": time.time() - t0}


@torch.no_grad()
def eval_preset(m: Preset, poses: np.ndarray, offsets: np.ndarray, seed: int = 0, noise: float = 0.0) -> dict:
    """Anchor MPJPE (cm, 52 joints) on held-out poses with bone-length variation."""
    gen = torch.Generator().manual_seed(seed)
    P, O = torch.from_numpy(poses), torch.from_numpy(offsets)
    e = []
    for i in range(0, len(P), 2048):
        idx = torch.arange(i, min(i + 2048, len(P)))
        x, tgt = _batch(P, O, idx, gen, m, noise)
        e.append((m(x) - tgt).norm(dim=-1).mean(-1))
    return {"anchor_mpjpe_cm": float(torch.cat(e).mean() * 100), "frames": int(len(P)), "input_noise_m": noise}
