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


def anchor_skeleton() -> dict:
    return {"names": list(anchor.NAMES), "parents": np.array(anchor.PARENTS, np.int32),
            "offsets": anchor.REST_OFFSETS.astype(np.float32),
            "rotations": np.tile(np.array([1, 0, 0, 0], np.float32), (anchor.J, 1))}


def export_core(model: models.Core, path: str, dtype: str = "f32") -> int:
    tensors, values = models.export_tensors(model.nets())
    values.update({
        "core.z_dim": str(model.z), "core.shape_dim": str(model.shape),
        "core.layout": "pose=52x3 normalised anchor (upe_train/normalise.py), joint-major; "
                       "encoder out = [z (z_dim) | z_o (shape_dim)]; offset_decoder(z_o) = offsets 52x3; "
                       "pose_decoder in = [z | offset_proj(offsets)]",
    })
    cid = tensors_id(tensors)
    upe_weights.write(path, tensors, dtype=dtype, module_kind="core", skeleton_name="anchor", core_id=cid,
                      skeleton=anchor_skeleton(), values=values)
    return cid


def export_topology(model: models.Topology, path: str, skeleton_name: str, core_id: int, skeleton: dict,
                    dtype: str = "f32") -> None:
    tensors, values = models.export_tensors(model.nets())
    values["topology.joints"] = str(model.joints)
    values["ik.output"] = "6D per joint, rotation.hpp convention [R00,R10,R20,R01,R11,R21]"
    upe_weights.write(path, tensors, dtype=dtype, module_kind="topology", skeleton_name=skeleton_name,
                      core_id=core_id, skeleton=skeleton, values=values)


def load_core(path: str) -> models.Core:
    """Rebuilds a Core from a weights file (inverse of export_core)."""
    import torch

    f = upe_weights.read(path)
    width = f.tensors["encoder.0.weight"].shape[0]
    m = models.Core(width=width, z=int(f.values["core.z_dim"]), shape=int(f.values["core.shape_dim"]))
    for name, net in m.nets().items():
        layers = upe_weights.mlp_layers(f, name)
        for lin, (w, b, act, _) in zip(net.layers, layers):
            lin.weight.data = torch.from_numpy(np.array(w))
            lin.bias.data = torch.from_numpy(np.array(b))
    return m
