"""Plain PyTorch modules of upe, every network a chain of Linear layers so the
runtime's MLP kernels run them (weights-format MLP convention: ``N.<i>.weight``
[out, in], ``N.<i>.bias``, KVAL ``N.activations``).

Core (anchor side, ~2.8M parameters):
  encoder e        : pose [156] -> [z (256) | z_o (SHAPE)]   (one chain, output split)
  offset_decoder   : z_o -> anchor offsets [156]
  offset_proj      : offsets [156] -> [PROJ]                (the "learned projection")
  pose_decoder d_p : [z | proj(offsets)] -> pose [156]
Per topology with Js joints (~0.7M + r):
  f  : skeleton joints [Js*3] -> anchor pose [156]
  g  : anchor pose [156] -> skeleton joints [Js*3]
  ik : [joints Js*3 | offsets Js*3] -> 6D local rotations [Js*6] (5 layers, 512 wide;
       6D in rotation.hpp's convention, decode with rotations.matrix_from_6d_torch)
Poses are normalised anchor positions (upe_train.normalise) in metres, flattened
joint-major (x, y, z per joint).
"""

from __future__ import annotations

from typing import Dict, Sequence

import numpy as np
import torch
from torch import nn

from . import anchor

POSE = anchor.J * 3
Z = 256
SHAPE = 32
PROJ = 128
ACT = "silu"


class MLP(nn.Module):
    """Linear layers with one activation name per layer (weights-format names)."""

    def __init__(self, sizes: Sequence[int], hidden_act: str = ACT, out_act: str = "linear"):
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        self.acts = [hidden_act] * (len(sizes) - 2) + [out_act]

    def forward(self, x):
        for lin, a in zip(self.layers, self.acts):
            x = lin(x)
            if a == "silu":
                x = torch.nn.functional.silu(x)
            elif a == "relu":
                x = torch.relu(x)
            elif a.startswith("leaky_relu"):
                x = torch.nn.functional.leaky_relu(x, float(a.split(":")[1]) if ":" in a else 0.01)
            elif a == "tanh":
                x = torch.tanh(x)
            elif a != "linear":
                raise ValueError(a)
        return x

    def export(self, name: str):
        """(tensors, values) in the weights-format MLP convention."""
        t = {}
        for i, lin in enumerate(self.layers):
            t[f"{name}.{i}.weight"] = lin.weight.detach().cpu().numpy().astype(np.float32)
            t[f"{name}.{i}.bias"] = lin.bias.detach().cpu().numpy().astype(np.float32)
        return t, {f"{name}.activations": " ".join(self.acts)}


class Core(nn.Module):
    """Works in metres: ``encode`` standardises the pose with the buffers pose_mean /
    pose_std, ``decode`` de-standardises; offsets likewise with offset_mean /
    offset_std (MODULE_CONTRACT.md section 2). Stats default to identity until
    ``set_stats`` is called (train_core does it from the training data)."""

    def __init__(self, width: int = 768, z: int = Z, shape: int = SHAPE, proj: int = PROJ):
        super().__init__()
        self.z, self.shape, self.proj = z, shape, proj
        self.encoder = MLP([POSE, width, width, width, z + shape])
        self.offset_decoder = MLP([shape, 256, 256, POSE])
        self.offset_proj = MLP([POSE, 256, proj])
        self.pose_decoder = MLP([z + proj, width, width, POSE])
        for n in ("pose", "offset"):
            self.register_buffer(n + "_mean", torch.zeros(POSE))
            self.register_buffer(n + "_std", torch.ones(POSE))

    def set_stats(self, pose_mean, pose_std, offset_mean, offset_std):
        for n, v in (("pose_mean", pose_mean), ("pose_std", pose_std), ("offset_mean", offset_mean),
                     ("offset_std", offset_std)):
            getattr(self, n).copy_(torch.as_tensor(np.asarray(v, np.float32).reshape(-1)))

    def encode(self, pose):
        h = self.encoder((pose.flatten(1) - self.pose_mean) / self.pose_std)
        return h[:, : self.z], h[:, self.z :]

    def decode_offsets(self, zo):
        return (self.offset_decoder(zo) * self.offset_std + self.offset_mean).view(-1, anchor.J, 3)

    def project(self, offsets):
        return self.offset_proj((offsets.flatten(1) - self.offset_mean) / self.offset_std)

    def decode(self, z, offsets):
        y = self.pose_decoder(torch.cat([z, self.project(offsets)], 1))
        return (y * self.pose_std + self.pose_mean).view(-1, anchor.J, 3)

    def forward(self, pose):
        z, zo = self.encode(pose)
        off = self.decode_offsets(zo)
        return self.decode(z, off), off, z, zo

    def nets(self) -> Dict[str, MLP]:
        return {"encoder": self.encoder, "offset_decoder": self.offset_decoder, "offset_proj": self.offset_proj,
                "pose_decoder": self.pose_decoder}

    def norms(self) -> Dict[str, np.ndarray]:
        """NORM vectors in the contract's per-network naming."""
        pm, ps = self.pose_mean.cpu().numpy(), self.pose_std.cpu().numpy()
        om, os_ = self.offset_mean.cpu().numpy(), self.offset_std.cpu().numpy()
        return {"encoder.input_mean": pm, "encoder.input_std": ps, "pose_decoder.output_mean": pm,
                "pose_decoder.output_std": ps, "offset_decoder.output_mean": om, "offset_decoder.output_std": os_,
                "offset_proj.input_mean": om, "offset_proj.input_std": os_}


def floor_std(s, floor: float = 1e-3):
    return np.maximum(np.asarray(s, np.float64), floor).astype(np.float32)


class Topology(nn.Module):
    def __init__(self, joints: int, width: int = 512, ik_width: int = 512):
        super().__init__()
        self.joints = joints
        self.f = MLP([joints * 3, width, width, POSE])
        self.g = MLP([POSE, width, width, joints * 3])
        self.ik = MLP([joints * 6, ik_width, ik_width, ik_width, ik_width, joints * 6])

    def nets(self) -> Dict[str, MLP]:
        return {"f": self.f, "g": self.g, "ik": self.ik}


def export_tensors(nets: Dict[str, MLP]):
    tensors, values = {}, {}
    for n, m in nets.items():
        t, v = m.export(n)
        tensors.update(t)
        values.update(v)
    return tensors, values


def parameter_count(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


# --------------------------------------------------------------------------- pose geometry (torch)

_PARENTS = torch.tensor(anchor.PARENTS[1:])


def rebuild(pose: torch.Tensor, new_offsets: torch.Tensor) -> torch.Tensor:
    """The pose [B, 52, 3] re-expressed with other bone offsets [B, 52, 3]: every bone
    keeps its current direction and takes the new length (exact for the anchor's
    offsets, which all lie along the rest directions). Root stays at the origin."""
    d = pose[:, 1:] - pose[:, _PARENTS]
    d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    bones = d * new_offsets[:, 1:].norm(dim=-1, keepdim=True)
    out = [pose[:, 0]]
    for j in range(1, anchor.J):
        out.append(out[anchor.PARENTS[j]] + bones[:, j - 1])
    return torch.stack(out, 1)


_MIRROR_PAIRS = torch.tensor(anchor.MIRROR)


def augment_offsets(off: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Augmented offsets for L_aug, one kind per sample (uniformly): global scale in
    [0.8, 1.25], per-bone scale in [0.85, 1.15] (left/right pairs share a factor), or
    another sample's offsets (a batch permutation)."""
    B = off.shape[0]
    kind = torch.randint(0, 3, (B,), generator=gen)
    g = torch.empty(B, 1, 1).uniform_(0.8, 1.25, generator=gen)
    pb = torch.empty(B, anchor.J, 1).uniform_(0.85, 1.15, generator=gen)
    pb = 0.5 * (pb + pb[:, _MIRROR_PAIRS])
    perm = torch.randperm(B, generator=gen)
    out = torch.where((kind == 0)[:, None, None], off * g, off * pb)
    return torch.where((kind == 2)[:, None, None], off[perm], out)
