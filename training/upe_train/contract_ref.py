"""A numpy-only reference of MODULE_CONTRACT.md: runs a core + topology module file
exactly as the contract describes (generic NORM rule, SPEC §7 MLPs, FK), without
any of the PyTorch model classes. Tests check it against the golden files, so the
contract text itself is verified; C++ can read this as an executable spec.

  python3 -m upe_train.contract_ref models/core_bf16.upew models/m21_bf16.upew models/m21_bf16_golden.upew
"""

from __future__ import annotations

import sys

import numpy as np

from .export import upe_weights
from .normalise import normalise
from .rotations import matrix_from_6d

ACT = {"linear": lambda x: x, "relu": lambda x: np.maximum(x, 0), "tanh": np.tanh,
       "silu": lambda x: x / (1 + np.exp(-x)), "sigmoid": lambda x: 1 / (1 + np.exp(-x))}


def net(f, name: str, x: np.ndarray) -> np.ndarray:
    """The contract's rule 0.1: input NORM, MLP, output NORM (absent = identity)."""
    n = f.norms
    x = np.asarray(x, np.float64)
    if name + ".input_mean" in n:
        x = (x - n[name + ".input_mean"]) / n[name + ".input_std"]
    for w, b, act, _ in upe_weights.mlp_layers(f, name):
        x = x @ np.asarray(w, np.float64).T + b
        x = ACT[act.split(":")[0]](x)
    if name + ".output_mean" in n:
        x = x * n[name + ".output_std"] + n[name + ".output_mean"]
    return x


def fk(R: np.ndarray, off: np.ndarray, parents) -> np.ndarray:
    p = np.zeros((R.shape[0], len(parents), 3))
    G = [R[:, 0]]
    for j in range(1, len(parents)):
        q = parents[j]
        p[:, j] = p[:, q] + np.einsum("nab,b->na", G[q], off[j])
        G.append(G[q] @ R[:, j])
    return p


def run(core_path: str, module_path: str, world: np.ndarray) -> dict:
    c, m = upe_weights.read(core_path), upe_weights.read(module_path)
    assert c.core_id == m.core_id, "module and core do not pair (core_id)"
    v = m.values
    Js = int(v["topology.joints"])
    Q, track, start = normalise(world, int(v["topology.root"]), int(v["topology.left_hip"]),
                                int(v["topology.right_hip"]))
    N = Q.shape[0]
    A = net(m, "f", Q.reshape(N, -1))
    h = net(c, "encoder", A)
    zd = int(c.values["core.z_dim"])
    z, zo = h[:, :zd], h[:, zd:]
    od = net(c, "offset_decoder", zo)
    rec = net(c, "pose_decoder", np.concatenate([z, net(c, "offset_proj", od)], 1))
    tgt = m.norms["anchor_offsets"]
    At = net(c, "pose_decoder", np.concatenate([z, np.repeat(net(c, "offset_proj", tgt[None]), N, 0)], 1))
    G = net(m, "g", At)
    off = np.array(m.skeleton["offsets"], np.float64)
    off[0] = 0
    r6 = net(m, "ik", np.concatenate([G, np.repeat(off.reshape(1, -1), N, 0)], 1))
    R = matrix_from_6d(r6.reshape(N, Js, 6))
    parents = list(m.skeleton["parents"])
    frame = v.get("ik.frame", "local")
    assert frame in ("local", "global"), f"ik.frame = {frame!r}"
    if frame == "global":  # rotations in the normalised frame: R_j = G_parent^T G_j
        Gr = R.copy()
        for j in range(1, Js):
            R[:, j] = Gr[:, parents[j]].transpose(0, 2, 1) @ Gr[:, j]
    return {"golden.root_track": track, "golden.joints": Q.reshape(N, -1), "golden.anchor": A, "golden.z": z,
            "golden.z_o": zo, "golden.offsets": od, "golden.anchor_rec": rec, "golden.anchor_target": At,
            "golden.g": G, "golden.r6": r6, "golden.fk": fk(R, off, parents).reshape(N, -1)}


def check(core_path: str, module_path: str, golden_path: str) -> float:
    g = upe_weights.read(golden_path)
    out = run(core_path, module_path, g.tensors["golden.world_joints"].astype(np.float64))
    worst = 0.0
    for k, v in out.items():
        ref = g.tensors[k]
        e = float(np.max(np.abs(v - ref) / (1 + np.abs(ref))))
        worst = max(worst, e)
        print(f"{k:24s} max rel err {e:.2e}")
    return worst


if __name__ == "__main__":
    w = check(*sys.argv[1:4])
    print("worst", w)
    sys.exit(0 if w < 1e-3 else 1)
