"""Cross-skeleton retarget metric (issue 3, JSON ``{"retarget": {...}}``).

Why exact: each target is a derived skeleton (upe_train.derive) of the source's
convention, and its held-out takes are the source's held-out takes re-expressed
on it with the same world joint positions, so the ground truth of the retarget
source -> target is known joint for joint.

Pipeline per test frame (MODULE_CONTRACT.md section 3, normalised frame; the root
track is shared by construction, so only the normalised pose is compared):
  A  = f_src(Q_src)                          (source module, base skeleton)
  z  = encoder(A)[:256]                      (frozen core)
  A' = pose_decoder([z, offset_proj(o)])     o = the take's subject as anchor offsets
                                             (the target character IS that subject on
                                             the derived skeleton)
  Q' = g_tgt(A')                             -> ``g_mpjpe_cm`` (joints before IK)
  R  = ik_tgt([Q' | target rest offsets])    -> FK -> ``mpjpe_cm`` (retargeted joints)
Errors: mean per-joint position error in cm over every target joint (End Sites
and inserted joints included; the root is 0 on both sides), accuracies = fraction
of frames whose worst joint is within 10 / 5 / 1 cm, as the IK metric.
``source_to_self`` runs the same pipeline with the source module as the target on
the un-derived takes: the floor that the core and f/g put under any retarget.
"""

from __future__ import annotations

from typing import Optional

import torch

from . import models
from .topology import TopoData, TopologyModule


def _stats(err: torch.Tensor) -> dict:
    worst = err.max(-1).values
    return {"mpjpe_cm": float(err.mean()), "acc10": float((worst <= 10).float().mean()),
            "acc5": float((worst <= 5).float().mean()), "acc1": float((worst <= 1).float().mean()),
            "frames": int(err.shape[0])}


@torch.no_grad()
def retarget_metric(src: TopologyModule, tgt: TopologyModule, data: TopoData, core: models.Core,
                    split: str = "test", batch: int = 2048) -> dict:
    """Metric of the retarget src -> tgt on ``data`` (the target's TopoData: its clips
    carry ``source_Q``; without it -- the source's own data -- the target is the
    source skeleton itself)."""
    for m in (src, tgt, core):
        m.eval()
    e_ik, e_g = [], []
    for c in (c for c in data.clips if c.split == split):
        qs = torch.from_numpy(c.source_Q if c.source_Q is not None else c.Q)
        qt = torch.from_numpy(c.Q)
        o = torch.from_numpy(c.anchor_offsets)[None]
        off = torch.from_numpy(c.offsets)
        for i in range(0, qs.shape[0], batch):
            a = src.to_anchor(qs[i:i + batch])
            z, _ = core.encode(a)
            a2 = core.decode(z, o.expand(z.shape[0], -1, -1))
            q2 = tgt.from_anchor(a2)
            _, _, pos = tgt.solve(q2, off[None].expand(q2.shape[0], -1, -1))
            e_g.append((q2 - qt[i:i + batch]).norm(dim=-1))
            e_ik.append((pos - qt[i:i + batch]).norm(dim=-1))
    if not e_ik:
        return {"frames": 0}
    eik, eg = torch.cat(e_ik) * 100, torch.cat(e_g) * 100
    out = _stats(eik)
    out["g_mpjpe_cm"] = float(eg.mean())
    out["g_acc5"] = float((eg.max(-1).values <= 5).float().mean())
    out["joints"] = int(eik.shape[1])
    return out


def describe(data: TopoData, src_conv: str, derive_name: Optional[str]) -> str:
    from . import derive

    if not derive_name:
        return f"{src_conv} -> {src_conv} (no derivation: the pipeline's floor)"
    d = derive.DERIVED[derive_name]
    return f"{d.base} -> {d.name} ({d.kind}: {', '.join(d.joints)}; {data.joints} joints)"
