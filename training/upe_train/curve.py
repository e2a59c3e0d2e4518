"""Held-out IK error against minutes of training motion (the paper's figure 5):
one topology module per data budget, each trained for the same wall-clock time
against the same frozen core, evaluated on the same test split."""

from __future__ import annotations

import copy
import json
from typing import List, Sequence

from . import topology


def cap_minutes(data: topology.TopoData, minutes: float, fps: float = 30.0) -> topology.TopoData:
    d = copy.copy(data)
    d.clips = []
    budget = int(round(minutes * 60 * fps))
    for c in data.clips:
        if c.split != "train":
            d.clips.append(c)
            continue
        n = min(budget, c.Q.shape[0])
        budget -= n
        if n > 0:
            c2 = copy.copy(c)
            for k in ("Q", "A", "R", "track", "world"):
                setattr(c2, k, getattr(c, k)[:n])
            d.clips.append(c2)
    return d


def run(data: topology.TopoData, core, minutes: Sequence[float], seconds: float, seed: int = 0,
        steps: int = 0, ik_frame: str = "", device: str = "cpu") -> List[dict]:
    """One point per data budget; ``steps`` > 0 gives every point the same step count
    (fair on a shared machine), else ``seconds`` of wall clock each; ``ik_frame`` as TopoConfig's."""
    out = []
    for m in minutes:
        d = cap_minutes(data, m)
        cfg = topology.TopoConfig(seconds=0 if steps else seconds, steps=steps or 1, parts="ik", seed=seed,
                                  ik_frame=ik_frame, device=device)
        model, hist = topology.train_topology(d, core, cfg)
        r = topology.eval_topology(model, d, None)
        out.append({"minutes": m, "train_frames": int(d.arrays("train")[0].shape[0]), "steps": hist["steps"],
                    **r["ik"]})
        print(json.dumps(out[-1]), flush=True)
    return out


def plot(rows: List[dict], path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r["minutes"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].plot(x, [r["mpjpe_cm"] for r in rows], "o-")
    ax[0].set_xscale("log", base=2)
    ax[0].set_xlabel("minutes of training motion")
    ax[0].set_ylabel("held-out IK MPJPE (cm)")
    ax[0].grid(alpha=0.3)
    for k, s in (("acc10", "o-"), ("acc5", "s-"), ("acc1", "^-")):
        ax[1].plot(x, [100 * r[k] for r in rows], s, label=k.replace("acc", "Acc@") + " cm")
    ax[1].set_xscale("log", base=2)
    ax[1].set_xlabel("minutes of training motion")
    ax[1].set_ylabel("poses within threshold (%)")
    ax[1].legend()
    ax[1].grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
