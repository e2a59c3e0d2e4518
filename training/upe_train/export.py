"""Export to the upe weights format through weights_format/upe_weights.py (the
shared reader/writer; never re-implemented here).

Core file: tensors encoder.* offset_decoder.* offset_proj.* pose_decoder.*, the
anchor skeleton in SKEL (52 joints, rest offsets, identity rest rotations), and
KVAL: activations, ``core.z_dim``, ``core.shape_dim``, ``core.layout`` (how the
encoder output splits and what the pose decoder takes). core_id = the first 8
bytes (little-endian) of sha256 over the f32 tensor bytes in name order.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from typing import Dict

import numpy as np

from . import anchor, models

_WF = os.path.join(os.path.dirname(__file__), "..", "..", "weights_format")
if _WF not in sys.path:
    sys.path.insert(0, os.path.abspath(_WF))
import upe_weights  # noqa: E402


def tensors_id(tensors: Dict[str, np.ndarray]) -> int:
    h = hashlib.sha256()
    for k in sorted(tensors):
        h.update(k.encode())
        h.update(np.ascontiguousarray(tensors[k], dtype="<f4").tobytes())
    return int.from_bytes(h.digest()[:8], "little")


def core_id(model: models.Core) -> int:
    """The core's id from its f32 tensors (independent of the export dtype)."""
    return tensors_id(models.export_tensors(model.nets())[0])


def anchor_skeleton() -> dict:
    return {"names": list(anchor.NAMES), "parents": np.array(anchor.PARENTS, np.int32),
            "offsets": anchor.REST_OFFSETS.astype(np.float32),
            "rotations": np.tile(np.array([1, 0, 0, 0], np.float32), (anchor.J, 1))}


def export_core(model: models.Core, path: str, dtype: str = "f32") -> int:
    tensors, values = models.export_tensors(model.nets())
    values.update({
        "core.z_dim": str(model.z), "core.shape_dim": str(model.shape), "core.proj_dim": str(model.proj),
        "core.norm": "v1",
        "core.layout": "pose=52x3 normalised anchor (upe_train/normalise.py), joint-major; "
                       "encoder out = [z (z_dim) | z_o (shape_dim)]; offset_decoder(z_o) = offsets 52x3; "
                       "pose_decoder in = [z | offset_proj(offsets)]; NORM per network (training/MODULE_CONTRACT.md)",
    })
    cid = core_id(model)
    upe_weights.write(path, tensors, dtype=dtype, module_kind="core", skeleton_name="anchor", core_id=cid,
                      skeleton=anchor_skeleton(), values=values, norms=model.norms())
    return cid


def export_topology(model, data, path: str, core_id: int, dtype: str = "f32", train_dirs=(),
                    extra_values=None) -> None:
    """Writes a topology module (MODULE_CONTRACT.md section 3). ``model`` a
    topology.TopologyModule, ``data`` its topology.TopoData (clips not needed);
    ``extra_values``: more KVAL entries (glTF characters: section 3.1)."""
    tensors, values = models.export_tensors({"f": model.f, "g": model.g, "ik": model.ik_for_export()})
    values.update({
        "topology.joints": str(model.joints), "topology.root": str(data.root),
        "topology.left_hip": str(data.lhip), "topology.right_hip": str(data.rhip),
        "topology.convention": data.convention, "topology.root_height_m": repr(float(data.root_height)),
        "topology.end_sites": "included", "topology.norm": "v1",
        "topology.train_dirs": json.dumps(list(train_dirs)),
        "ik.output": "6D per joint (End Sites included), rotation.hpp convention [R00,R10,R20,R01,R11,R21]; "
                     + ("rotations in the normalised frame, local = G_parent^T G_j" if model.ik_global else
                        "full local rotations, root in the facing frame"),
        "ik.frame": "global" if model.ik_global else "local",
        "ik.input": "[normalised joints Js*3 | SKEL rest offsets Js*3 with joint 0 zeroed], metres",
    })
    values.update(extra_values or {})
    norms = model.norms()
    norms["anchor_offsets"] = np.asarray(data.anchor_offsets, np.float32).reshape(-1)
    upe_weights.write(path, tensors, dtype=dtype, module_kind="topology", skeleton_name=data.convention,
                      core_id=core_id, skeleton=data.skeleton(), values=values, norms=norms)


def _load_mlps(f, nets: Dict[str, models.MLP]) -> None:
    import torch

    for name, net in nets.items():
        layers = upe_weights.mlp_layers(f, name)
        if len(layers) != len(net.layers):
            raise ValueError(f"{name}: {len(layers)} layers in the file, {len(net.layers)} in the model")
        for lin, (w, b, act, _) in zip(net.layers, layers):
            lin.weight.data = torch.from_numpy(np.array(w, np.float32))
            lin.bias.data = torch.from_numpy(np.array(b, np.float32))


def load_topology_file(path: str):
    """(TopologyModule, TopoData without clips, WeightsFile) from a module file (weights
    dequantised to f32 exactly as stored)."""
    from . import topology

    f = upe_weights.read(path)
    sk = f.skeleton
    v = f.values
    Js = int(v["topology.joints"])
    m = topology.TopologyModule(Js, list(sk["parents"]), f.tensors["f.0.weight"].shape[0],
                                f.tensors["ik.0.weight"].shape[0])
    _load_mlps(f, {"f": m.f, "g": m.g, "ik": m.ik})
    frame = v.get("ik.frame", "local")
    if frame not in ("local", "global"):
        raise ValueError(f"{path}: ik.frame = {frame!r}, expected 'local' or 'global'")
    m.set_ik_global(frame == "global")
    n = f.norms
    m.set_stats(n["f.input_mean"], n["f.input_std"], n["ik.input_mean"][Js * 3:], n["ik.input_std"][Js * 3:],
                n["f.output_mean"], n["f.output_std"])
    data = topology.TopoData(v["topology.convention"], list(sk["names"]), [int(p) for p in sk["parents"]],
                             np.array(sk["offsets"]), n["anchor_offsets"].reshape(anchor.J, 3), int(v["topology.root"]),
                             int(v["topology.left_hip"]), int(v["topology.right_hip"]),
                             float(v["topology.root_height_m"]))
    return m, data, f


def write_golden(core_path: str, module_path: str, world: np.ndarray, out_path: str, source: str = "") -> dict:
    """Golden file (MODULE_CONTRACT.md section 6) for a module: ``world`` [N, Js, 3]
    consecutive world frames; every stage computed in float32 PyTorch from the
    weights exactly as stored in the two files."""
    import torch

    from . import normalise, topology

    core = load_core(core_path)
    core.eval()
    mod, data, mf = load_topology_file(module_path)
    mod.eval()
    Q, track, start = normalise.normalise(world, data.root, data.lhip, data.rhip)
    off = np.array(data.skel_offsets, np.float32).copy()
    off[0] = 0
    with torch.no_grad():
        q = torch.from_numpy(Q.astype(np.float32))
        N = q.shape[0]
        fin = (q.flatten(1) - mod.j_mean) / mod.j_std
        A = mod.to_anchor(q)
        h = core.encoder((A.flatten(1) - core.pose_mean) / core.pose_std)
        z, zo = h[:, : core.z], h[:, core.z:]
        od = core.decode_offsets(zo)
        proj_own = core.project(od)
        rec = core.decode(z, od)
        tgt = torch.from_numpy(np.asarray(data.anchor_offsets, np.float32).reshape(1, anchor.J, 3))
        proj_t = core.project(tgt)
        At = core.decode(z, tgt.expand(N, -1, -1))
        G = mod.from_anchor(At)
        O = torch.from_numpy(off)[None].expand(N, -1, -1)
        ik_in = torch.cat([(G.flatten(1) - mod.j_mean) / mod.j_std, (O.flatten(1) - mod.o_mean) / mod.o_std], 1)
        r6 = mod.ik6(G, O)
        r6q = mod.ik6(q, O)
        fk = topology.fk_torch(mod.local_rotations(r6), O, data.parents)
    t = {
        "golden.world_joints": world.astype(np.float32), "golden.root_track": track.astype(np.float32),
        "golden.start": np.asarray(start, np.float32), "golden.joints": Q.reshape(N, -1).astype(np.float32),
        "golden.f_input": fin, "golden.anchor": A.reshape(N, -1), "golden.encoder_out": h, "golden.z": z,
        "golden.z_o": zo, "golden.offsets": od.reshape(N, -1), "golden.proj_own": proj_own,
        "golden.anchor_rec": rec.reshape(N, -1), "golden.target_offsets": tgt.reshape(-1),
        "golden.proj_target": proj_t.reshape(-1), "golden.anchor_target": At.reshape(N, -1),
        "golden.g": G.reshape(N, -1), "golden.ik_offsets": off.reshape(-1), "golden.ik_input": ik_in,
        "golden.r6": r6.reshape(N, -1), "golden.r6_joints": r6q.reshape(N, -1), "golden.fk": fk.reshape(N, -1),
    }
    t = {k: np.ascontiguousarray(np.asarray(v, np.float32)) for k, v in t.items()}
    cf = upe_weights.read(core_path)
    values = {"golden.module": os.path.basename(module_path), "golden.core": os.path.basename(core_path),
              "golden.frames": str(N), "golden.source": source,
              "golden.weights_dtype": ",".join(sorted(set(mf.dtypes.values()) | set(cf.dtypes.values()))),
              "golden.precision": "float32 PyTorch 1.13 CPU; compare with a relative tolerance ~1e-4 (f32 accumulation "
                                  "order differs)"}
    upe_weights.write(out_path, t, dtype="f32", module_kind="golden", skeleton_name=data.convention,
                      core_id=mf.core_id, values=values)
    return t


def load_core(path: str) -> models.Core:
    """Rebuilds a Core from a weights file (inverse of export_core)."""
    f = upe_weights.read(path)
    width = f.tensors["encoder.0.weight"].shape[0]
    m = models.Core(width=width, z=int(f.values["core.z_dim"]), shape=int(f.values["core.shape_dim"]),
                    proj=int(f.values.get("core.proj_dim", models.PROJ)))
    _load_mlps(f, m.nets())
    if "encoder.input_mean" in f.norms:
        m.set_stats(f.norms["encoder.input_mean"], f.norms["encoder.input_std"],
                    f.norms["offset_decoder.output_mean"], f.norms["offset_decoder.output_std"])
    return m


def export_preset(model, path: str, core_id: int, dtype: str = "f32") -> None:
    """Preset module (MODULE_CONTRACT.md section 5): network ``f`` from the preset's
    pseudo-hip input to the anchor; SKEL = the anchor restricted to the subset."""
    tensors, values = models.export_tensors({"f": model.f})
    idx = model.idx
    pos = {j: k for k, j in enumerate(idx)}
    sk = anchor_skeleton()
    parents = np.array([-1 if anchor.PARENTS[j] < 0 else pos[anchor.PARENTS[j]] for j in idx], np.int32)
    skel = {"names": list(model.names), "parents": parents, "offsets": sk["offsets"][idx],
            "rotations": sk["rotations"][idx]}
    values.update({"preset.name": model.name, "preset.joints": ",".join(model.names),
                   "preset.input": "pseudo-hip: hips -> mid +- (shoulder width / 2) * unit(l - r), pelvis -> mid; "
                                   "then normalise.py with root = pelvis; joints in SKEL order, metres",
                   "preset.output": "anchor pose 52x3, anchor normalisation (pelvis origin), metres"})
    upe_weights.write(path, tensors, dtype=dtype, module_kind="preset", skeleton_name=model.name, core_id=core_id,
                      skeleton=skel, values=values, norms=model.norms())
