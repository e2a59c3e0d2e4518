"""Per-skeleton modules: f (skeleton joints -> anchor), g (anchor -> skeleton joints)
and r = ``ik`` (neural IK: normalised joints + the skeleton's offsets -> 6D local
rotations), trained against a frozen core. Layouts, normalisation and the meaning
of every input/output: training/MODULE_CONTRACT.md section 3.

Data (``load_dirs``): every BVH take (or AMC take with its subject's ASF) under the
given directories (one skeleton convention), read with upe_train.bvh / upe_train.asf, mapped to the anchor (upe_train.mapping),
both normalised in one frame: origin at the source root, facing from the source
hips (= the anchor's pelvis and hips, exactly). Takes listed in
training/split_manifest.json keep their split; other takes are split by file
(sha1 of the file name: first -> test, second -> val when >= 6 files).
The IK ground truth is the file's own local rotations, the root's rotated into the
facing frame (R_0' = R_y(-theta) R_0), End Sites identity; FK of those with the
root at the origin reproduces the normalised joints exactly.

Loss (positions in centimetres, mean squared over joints and coordinates):
  L = lambda_anchor (L_to + L_from) + lambda_ik L_ik + lambda_ae L_ae
  L_to   = |f(Q) - A|^2                 A: anchor pose of the frame
  L_from = |g(A) - Q|^2
  L_ik   = |FK(r(Q', o'), o') - Q'|^2 + lambda_rot L_rot + lambda_worst max_j |FK_j - Q'_j|^2
           L_rot = |r6 - r6_gt|^2 (``rot_loss`` "6d", rounds 1-5) or |R(r6) - R_gt|^2 ("matrix",
           on the orthonormalised rotations). Why "matrix": joint positions leave a bone's twist
           free (a parent turned 180 deg about its one child bone, the child turned back, gives the
           same joints), and the raw-6D term cannot pull a flipped joint back: its gradient
           shrinks the 6D vector through zero, where the rotation is undefined and the position
           term pushes back (measured: 20% of daz's test joint rotations more than 90 deg off);
           on the matrices the way back is a continuous turn.
           (o' = offsets with bone-length variation: global x[0.85, 1.15] and
            per-bone x[0.9, 1.1], with ``offset_aug_deg`` each also turned by a random
            rotation; Q' = FK(R', o'), R' = the captured rotations, for
            half the batch mixed across frames per joint and perturbed by ~12 deg
            (augment_rotations), re-faced to the canonical facing: the takes of most
            conventions are under a minute, far too few poses for r alone)
  L_ae   = |g(core(f(Q))) - Q|^2        core = d_p(z, d_o(z_o)) of the frozen core
           (on every ``ae_every``-th step: the core pass costs more than f, g and r together)
Each part is trainable alone (``parts``), so a new skeleton never touches the core
and f/g can be retrained without r and vice versa.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch
from torch import nn

from . import anchor, bvh, conventions, dataset, mapping, models, normalise
from .rotations import matrix_from_6d_torch, yaw_rotation

MANIFEST = os.path.join(os.path.dirname(__file__), "..", "split_manifest.json")


# --------------------------------------------------------------------------- data


@dataclass
class TopoClip:
    path: str
    split: str
    Q: np.ndarray  # [F, Js, 3] normalised skeleton joints (metres)
    A: np.ndarray  # [F, 52, 3] normalised anchor
    R: np.ndarray  # [F, Js, 3, 3] local rotations, root in the facing frame
    offsets: np.ndarray  # [Js, 3] rest offsets, joint 0 zeroed
    anchor_offsets: np.ndarray  # [52, 3]
    track: np.ndarray  # [F, 4]
    start: np.ndarray  # [3]
    world: np.ndarray  # [F, Js, 3] world joints (for golden files)
    skel_offsets: np.ndarray  # [Js, 3] the file's rest offsets (metres, root's kept)
    source_Q: Optional[np.ndarray] = None  # derived skeletons: the base take's normalised joints


@dataclass
class TopoData:
    convention: str
    names: List[str]
    parents: List[int]
    skel_offsets: np.ndarray  # [Js, 3] SKEL rest offsets (root's as in the file)
    anchor_offsets: np.ndarray  # [52, 3] of the SKEL clip
    root: int
    lhip: int
    rhip: int
    root_height: float
    clips: List[TopoClip] = field(default_factory=list)
    extra_frames: int = 0  # training frames transferred from other conventions (last in arrays("train"))

    @property
    def joints(self) -> int:
        return len(self.names)

    def anchor_map(self, split: str = "train"):
        """(W [frames, 22, Js] as (per-clip table [C, 22, Js], clip index per frame [F]),
        per side (source wrist, source elbow)): the body correspondence of each take
        (anchor.body_weights at its own rest: the spine weights follow each subject's
        proportions), in ``arrays(split)`` frame order, for the f/g pose augmentation;
        None for skeletons without an anchor.CONVENTIONS entry (derived skeletons)."""
        if self.convention not in anchor.CONVENTIONS:
            return None
        cl = [c for c in self.clips if c.split == split]
        W = np.stack([anchor.body_weights(self.names, self.parents, conventions.rest_positions(self.parents, c.skel_offsets),
                                          self.convention) for c in cl])
        idx = np.concatenate([np.full(c.Q.shape[0], i) for i, c in enumerate(cl)])
        hands = [(anchor.source_joint(self.names, self.convention, s, "wrist"),
                  anchor.source_joint(self.names, self.convention, s, "elbow")) for s in ("left", "right")]
        return (torch.from_numpy(W.astype(np.float32)), torch.from_numpy(idx)), hands

    def arrays(self, split: str):
        cl = [c for c in self.clips if c.split == split]
        if not cl:
            Js = self.joints
            return (np.zeros((0, Js, 3), np.float32), np.zeros((0, 52, 3), np.float32),
                    np.zeros((0, Js, 3, 3), np.float32), np.zeros((0, Js, 3), np.float32))
        Q = np.concatenate([c.Q for c in cl]).astype(np.float32)
        A = np.concatenate([c.A for c in cl]).astype(np.float32)
        R = np.concatenate([c.R for c in cl]).astype(np.float32)
        O = np.concatenate([np.broadcast_to(c.offsets, c.Q.shape) for c in cl]).astype(np.float32)
        return Q, A, R, O

    def skeleton(self) -> dict:
        """The SKEL section (weights format): the skeleton as the C++ BVH reader gives it."""
        return {"names": list(self.names), "parents": np.array(self.parents, np.int32),
                "offsets": self.skel_offsets.astype(np.float32),
                "rotations": np.tile(np.array([1, 0, 0, 0], np.float32), (self.joints, 1))}


def _manifest_splits() -> Dict[str, str]:
    try:
        with open(MANIFEST) as fh:
            m = json.load(fh)
    except OSError:
        return {}
    return {f: s for s, v in m["splits"].items() for f in v["files"]}


def _takes(dirs: Sequence[str], root: str):
    """(path, Take or None) for every BVH under dirs; known takes use dataset.SUBSETS."""
    known = {os.path.realpath(os.path.join(root, t.path)): t for t in dataset.list_takes(root)}
    out = []
    for d in dirs:
        for p in sorted(glob.glob(os.path.join(d, "**", "*.bvh"), recursive=True)):
            p = os.path.realpath(p)
            kp = p if p in known else None
            if kp is None and os.path.basename(os.path.dirname(p)) in ("daz_friendly_acrnn",) and \
                    os.path.basename(p) == "standard.bvh":
                continue  # the acRNN skeleton template, not a take
            if kp is None and "scaled_" in os.path.basename(p):
                continue  # max_friendly duplicates (dataset.SUBSETS)
            if kp is None and os.path.basename(p) == "t_rest_template.bvh":
                continue
            out.append((p, known.get(kp) if kp else None))
        for p in sorted(glob.glob(os.path.join(d, "**", "*.amc"), recursive=True)):
            out.append((os.path.realpath(p), None))
    return out


def asf_for(amc: str) -> str:
    """The ASF of an AMC: <subject>.asf or <subject>-*.asf next to it (CMU naming)."""
    d, n = os.path.split(amc)
    subj = n.split("_")[0]
    c = [p for p in sorted(glob.glob(os.path.join(d, "*.asf")))
         if os.path.basename(p) == subj + ".asf" or os.path.basename(p).startswith(subj + "-")]
    if not c:
        raise ValueError(f"no ASF for {amc}")
    return c[0]


def _file_splits(paths: List[str]) -> Dict[str, str]:
    keys = sorted(paths, key=lambda p: hashlib.sha1(os.path.basename(p).encode()).hexdigest())
    out = {p: "train" for p in paths}
    if len(keys) >= 2:
        out[keys[0]] = "test"
    if len(keys) >= 6:
        out[keys[1]] = "val"
    return out


def clip_from_motion(m: bvh.Motion, seed: int, path: str = "", split: str = "train",
                     anchor_from: Optional[bvh.Motion] = None, hips: Optional[tuple] = None) -> TopoClip:
    """One take as module data. ``anchor_from`` (a derived skeleton's base motion,
    upe_train.derive: same world positions) supplies the anchor poses and subject
    offsets, ``hips`` the (left, right) hip indices in ``m``; by default both come
    from ``m``'s own convention. ``source_Q`` of the clip is then the base take's
    normalised joints (the source side of the retarget metric)."""
    sk = m.skeleton
    c = mapping.to_anchor(anchor_from or m, seed)
    root = 0
    if hips is None:
        conv = anchor.identify(sk.names)
        hips = (anchor.source_joint(sk.names, conv, "left", "hip"), anchor.source_joint(sk.names, conv, "right", "hip"))
    lh, rh = hips
    world = c.source_positions if anchor_from is None else bvh.fk(m)[0]
    theta = normalise.facing_yaw(world, lh, rh)
    Q = normalise.apply_frame(world, theta, world[:, root])
    A = normalise.apply_frame(c.positions, theta, world[:, root])
    _, track, start = normalise.normalise(world, root, lh, rh)
    R = m.rotations.copy()
    R[:, 0] = yaw_rotation(-theta) @ R[:, 0]
    R[:, sk.is_end_site] = np.eye(3)
    off = sk.offsets.copy()
    off[0] = 0
    clip = TopoClip(path, split, Q.astype(np.float32), A.astype(np.float32), R.astype(np.float32),
                    off.astype(np.float32), c.offsets.astype(np.float32), track.astype(np.float32),
                    start, world.astype(np.float32), sk.offsets.copy())
    if anchor_from is not None:
        clip.source_Q = normalise.apply_frame(c.source_positions, theta, world[:, root]).astype(np.float32)
    return clip


def _hips_of(sk: bvh.Skeleton, base: bvh.Skeleton) -> tuple:
    """A derived skeleton's hip indices: the base convention's hip joints, by name."""
    conv = anchor.identify(base.names)
    return tuple(sk.names.index(base.names[anchor.source_joint(base.names, conv, s, "hip")])
                 for s in ("left", "right"))


def load_dirs(dirs: Sequence[str], root: str = dataset.DATA_ROOT, minutes: Optional[float] = None,
              progress: bool = True, fps: float = dataset.FPS, derive: Optional[str] = None,
              character: Optional[str] = None, extra_dirs: Sequence[str] = ()) -> TopoData:
    """All takes of one skeleton convention under ``dirs``; ``minutes`` caps the
    training split (takes in file order, the last one cut). ``derive`` (a name in
    upe_train.derive.DERIVED) re-expresses every take on that derived skeleton
    first (same world positions; the anchor comes from the base take);
    ``character`` (upe_train.characters.CHARACTERS) transfers every take onto that
    glTF character (its module's training / test motion). ``extra_dirs``: the
    manifest *training* takes of other conventions there, transferred onto this
    skeleton (characters.transfer) and added to the training split, for
    conventions with too little motion of their own; their held-out takes never enter."""
    takes = _takes(dirs, root)
    if not takes:
        raise ValueError(f"no .bvh files under {list(dirs)}")
    msplit = _manifest_splits()
    fsplit = _file_splits([p for p, t in takes if t is None])
    data: Optional[TopoData] = None
    if character:
        from . import characters

        char_sk = characters.skeleton(character, root)[0]
    it = takes
    if progress:
        from tqdm import tqdm

        it = tqdm(takes, desc="takes", leave=False)
    for p, t in it:
        if t is not None:
            m = dataset.load_take(t, root)
            split = msplit.get(t.path, "train")
            seed = mapping.seed_of(t.group + "/" + t.name)
        elif p.endswith(".amc"):
            from . import asf

            m = asf.load(asf_for(p), p, fps=fps)
            split = fsplit[p]
            seed = mapping.seed_of(os.path.basename(p))
        else:
            m = dataset.load_bvh(p, fps=fps)  # a directory vote where a take's up cannot be inferred
            split = fsplit[p]
            seed = mapping.seed_of(os.path.basename(p))
        if character:
            m = characters.transfer(m, char_sk, characters.CHARACTERS[character])
        if derive:
            from . import derive as derive_mod

            base, m = derive_mod.derive(m, derive)
            hips = _hips_of(m.skeleton, base.skeleton)
            clip = clip_from_motion(m, seed, p, split, anchor_from=base, hips=hips)
        else:
            clip = clip_from_motion(m, seed, p, split)
        sk = m.skeleton
        if data is None:
            if derive:
                conv, (lh, rh) = derive, hips
            else:
                conv = anchor.identify(sk.names)
                lh, rh = (anchor.source_joint(sk.names, conv, s, "hip") for s in ("left", "right"))
            rest = conventions.rest_positions(sk.parents, sk.offsets)
            data = TopoData(conv, list(sk.names), list(sk.parents), sk.offsets.copy(), clip.anchor_offsets,
                            0, lh, rh, float(rest[0, 1] - rest[:, 1].min()))
            own_skeleton = sk
        elif sk.names != data.names or list(sk.parents) != data.parents:
            raise ValueError(f"{p}: a different skeleton than {data.clips[0].path} (one convention per module)")
        data.clips.append(clip)
    if extra_dirs:
        if derive or character or minutes is not None:
            raise ValueError("extra_dirs is for a convention's own skeleton (no derive / character / minutes)")
        from . import characters

        spec = characters.Character(data.convention)
        for p, t in _takes(extra_dirs, root):
            if t is None or msplit.get(t.path) != "train":
                continue
            m = characters.transfer(dataset.load_take(t, root), own_skeleton, spec)
            data.clips.append(clip_from_motion(m, mapping.seed_of(t.group + "/" + t.name), p, "train"))
            data.extra_frames += data.clips[-1].Q.shape[0]
    # The SKEL / anchor_offsets come from the first training take.
    first = next((c for c in data.clips if c.split == "train"), data.clips[0])
    data.anchor_offsets = first.anchor_offsets
    data.skel_offsets = first.skel_offsets
    rest = conventions.rest_positions(data.parents, data.skel_offsets)
    data.root_height = float(rest[0, 1] - rest[:, 1].min())
    if minutes is not None:
        budget = int(round(minutes * 60 * fps))
        for c in data.clips:
            if c.split != "train":
                continue
            n = min(budget, c.Q.shape[0])
            budget -= n
            if n < c.Q.shape[0]:
                for k in ("Q", "A", "R", "track", "world", "source_Q"):
                    if getattr(c, k) is not None:
                        setattr(c, k, getattr(c, k)[:n])
        data.clips = [c for c in data.clips if c.Q.shape[0] > 0]
    return data


# --------------------------------------------------------------------------- model


def local_from_global(G: torch.Tensor, parents: Sequence[int]) -> torch.Tensor:
    """Local rotations [B, J, 3, 3] from rotations in the normalised frame: R_0 = G_0, R_j = G_p^T G_j."""
    p = [max(q, 0) for q in parents]
    R = G[:, p].transpose(-1, -2) @ G
    return torch.cat([G[:, :1], R[:, 1:]], 1)


def fk_torch(R: torch.Tensor, off: torch.Tensor, parents: Sequence[int]) -> torch.Tensor:
    """Joint positions [B, J, 3], root at the origin, from local rotations [B, J, 3, 3]
    and offsets [B, J, 3] (contract: G_j = G_p R_j, p_j = p_p + G_p o_j)."""
    return fk_global(R, off, parents)[0]


class TopologyModule(nn.Module):
    """f, g, ik with the contract's normalisation as buffers (metres in and out)."""

    def __init__(self, joints: int, parents: Sequence[int], width: int = 512, ik_width: int = 512):
        super().__init__()
        self.joints, self.parents = joints, list(parents)
        self.net = models.Topology(joints, width=width, ik_width=ik_width)
        J3 = joints * 3
        for n, k in (("j_mean", J3), ("j_std", J3), ("o_mean", J3), ("o_std", J3), ("a_mean", models.POSE),
                     ("a_std", models.POSE)):
            self.register_buffer(n, torch.zeros(k) if n.endswith("mean") else torch.ones(k))
        self.register_buffer("ik_frame_global", torch.zeros((), dtype=torch.bool))

    @property
    def f(self):
        return self.net.f

    @property
    def g(self):
        return self.net.g

    @property
    def ik(self):
        return self.net.ik

    def set_stats(self, j_mean, j_std, o_mean, o_std, a_mean, a_std):
        for n, v in zip(("j_mean", "j_std", "o_mean", "o_std", "a_mean", "a_std"),
                        (j_mean, j_std, o_mean, o_std, a_mean, a_std)):
            getattr(self, n).copy_(torch.as_tensor(np.asarray(v, np.float32).reshape(-1)))

    def to_anchor(self, Q):
        y = self.f((Q.flatten(1) - self.j_mean) / self.j_std)
        return (y * self.a_std + self.a_mean).view(-1, anchor.J, 3)

    def from_anchor(self, A):
        y = self.g((A.flatten(1) - self.a_mean) / self.a_std)
        return (y * self.j_std + self.j_mean).view(-1, self.joints, 3)

    def ik6(self, Q, off):
        q = (Q.flatten(1) - self.j_mean) / self.j_std
        if self.bone_inputs:
            q = q @ self.ik_bone_A.T + self.ik_bone_c
        x = torch.cat([q, (off.flatten(1) - self.o_mean) / self.o_std], 1)
        return self.ik(x).view(-1, self.joints, 6)

    # r's first layer can be trained on normalised *bone vectors* (child joint minus parent joint) instead of
    # normalised joint positions: both are linear in the joints, so the file keeps the contract's input and the
    # map is folded into the first layer at export (``ik_for_export``). Why: a rotation is set by the bone's
    # direction, a small difference of two joint positions that each swing over the whole reach; normalised
    # by the position spread that difference reaches the network tiny, and Adam's per-weight steps do not see
    # through a reparametrisation.
    @property
    def bone_inputs(self) -> bool:
        return hasattr(self, "ik_bone_A")

    def enable_bone_inputs(self, Q_train: np.ndarray, keep_function: bool = True) -> None:
        """Switches r to bone-vector inputs whose normalisation comes from ``Q_train`` [N, Js, 3];
        with ``keep_function`` the first layer is re-expressed so r computes exactly what it did."""
        A, c = bone_input_map(self.parents, Q_train, self.j_mean.double().numpy(), self.j_std.double().numpy())
        self._set_bone_map(torch.from_numpy(A).float(), torch.from_numpy(c).float())
        lin, J3 = self.ik.layers[0], self.joints * 3
        if not keep_function:
            lin.reset_parameters()
            return
        with torch.no_grad():
            W, b = lin.weight.double(), lin.bias.double()
            Wq = torch.linalg.solve(torch.from_numpy(A).T, W[:, :J3].T).T  # W_q A^-1
            lin.weight[:, :J3] = Wq.float()
            lin.bias.copy_((b - Wq @ torch.from_numpy(c)).float())

    def _set_bone_map(self, A: torch.Tensor, c: torch.Tensor) -> None:
        self.register_buffer("ik_bone_A", A)
        self.register_buffer("ik_bone_c", c)

    def ik_for_export(self) -> models.MLP:
        """r on the contract's input: the bone map folded into a copy of the first layer."""
        if not self.bone_inputs:
            return self.ik
        import copy

        net, J3 = copy.deepcopy(self.ik), self.joints * 3
        lin = net.layers[0]
        with torch.no_grad():
            A, c = self.ik_bone_A.double(), self.ik_bone_c.double()
            W = lin.weight.double()
            lin.bias.copy_((lin.bias.double() + W[:, :J3] @ c).float())
            lin.weight[:, :J3] = (W[:, :J3] @ A).float()
        return net

    # r's 6D outputs are each joint's *local* rotation (the file's contract), or with ``ik_global`` its
    # rotation in the normalised frame (G_j), the local ones following as G_parent^T G_j. Why: a joint's
    # global rotation sets its bone's direction on its own, while a local one also carries every error of
    # the joints above it, so the subtree swings with each ancestor's mistake.
    @property
    def ik_global(self) -> bool:
        return bool(self.ik_frame_global)

    def set_ik_global(self, on: bool) -> None:
        self.ik_frame_global.fill_(bool(on))

    def local_rotations(self, r6: torch.Tensor) -> torch.Tensor:
        """r's 6D output [B, J, 6] as local rotations [B, J, 3, 3] (the file's ik.frame applied)."""
        R = matrix_from_6d_torch(r6)
        return local_from_global(R, self.parents) if self.ik_global else R

    def solve(self, Q, off):
        """(6D [B, J, 6], local rotations [B, J, 3, 3], FK positions [B, J, 3])."""
        r6 = self.ik6(Q, off)
        R = self.local_rotations(r6)
        return r6, R, fk_torch(R, off, self.parents)

    def norms(self) -> Dict[str, np.ndarray]:
        jm, js = self.j_mean.numpy(), self.j_std.numpy()
        am, as_ = self.a_mean.numpy(), self.a_std.numpy()
        im = np.concatenate([jm, self.o_mean.numpy()])
        is_ = np.concatenate([js, self.o_std.numpy()])
        return {"f.input_mean": jm, "f.input_std": js, "f.output_mean": am, "f.output_std": as_,
                "g.input_mean": am, "g.input_std": as_, "g.output_mean": jm, "g.output_std": js,
                "ik.input_mean": im, "ik.input_std": is_}


def bone_input_map(parents: Sequence[int], Q_train: np.ndarray, j_mean: np.ndarray, j_std: np.ndarray):
    """(A, c) with B_n = A Q_n + c: normalised joints Q_n (flattened, ``j_mean``/``j_std``) to bone
    vectors (joint minus parent; the root's own position) normalised by their spread in ``Q_train``.
    A is invertible: parents precede children, so the joint-to-bone map is unit lower-triangular."""
    J = len(parents)
    T = np.eye(J)
    for j, p in enumerate(parents):
        if p >= 0:
            T[j, p] -= 1.0
    T3 = np.kron(T, np.eye(3))  # flattened order joint*3 + axis
    B = np.asarray(Q_train, np.float64).reshape(len(Q_train), -1) @ T3.T
    b_mean, b_std = B.mean(0), models.floor_std(B.std(0))
    return T3 * j_std[None, :] / b_std[:, None], (T3 @ j_mean - b_mean) / b_std


def augment_bone_lengths(off: torch.Tensor, gen: torch.Generator, amount: float = 1.0,
                         direction_deg: float = 0.0) -> torch.Tensor:
    """Offsets scaled globally x[1 -/+ 0.15 amount] and per bone x[1 -/+ 0.1 amount]; with
    ``direction_deg`` each offset is also turned by a random rotation (N(0, direction_deg) per
    axis): other subjects of one skeleton convention differ in bone directions too (the ASF
    subjects by up to 12 degrees), not only in lengths."""
    B, J, _ = off.shape
    g = torch.empty(B, 1, 1).uniform_(1 - 0.15 * amount, 1 + 0.15 * amount, generator=gen)
    pb = torch.empty(B, J, 1).uniform_(1 - 0.1 * amount, 1 + 0.1 * amount, generator=gen)
    out = off * g * pb
    if direction_deg > 0:
        v = torch.randn(B, J, 3, generator=gen) * (direction_deg * np.pi / 180)
        out = (_axis_angle_matrix(v) @ out[..., None])[..., 0]
    return out


def _axis_angle_matrix(v: torch.Tensor) -> torch.Tensor:
    """Rodrigues: rotation vectors [..., 3] -> matrices [..., 3, 3]."""
    th = v.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    k = v / th
    K = torch.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K = K - K.transpose(-1, -2)
    s, c = torch.sin(th)[..., None], torch.cos(th)[..., None]
    return torch.eye(3) + s * K + (1 - c) * (K @ K)


def augment_rotations(R: torch.Tensor, gen: torch.Generator, is_end: torch.Tensor, frac: float = 0.5,
                      mix: float = 0.3, noise_deg: float = 12.0) -> torch.Tensor:
    """New poses for IK training (the captured takes are short): for a fraction of the
    batch, each joint's local rotation is taken from another frame of the batch with
    probability ``mix`` and perturbed by a random rotation (N(0, noise_deg) per axis).
    End Sites stay identity. The caller re-normalises the facing."""
    B, J = R.shape[:2]
    sel = torch.rand(B, 1, generator=gen) < frac
    other = torch.randint(0, B, (B, J), generator=gen)
    take = (torch.rand(B, J, generator=gen) < mix) & sel
    Rm = torch.where(take[..., None, None], R[other, torch.arange(J)[None]], R)
    v = torch.randn(B, J, 3, generator=gen) * (noise_deg * np.pi / 180)
    v = v * (sel & ~is_end[None])[..., None]
    return _axis_angle_matrix(v) @ Rm


def fk_global(R: torch.Tensor, off: torch.Tensor, parents: Sequence[int]):
    """fk_torch that also returns the world rotations [B, J, 3, 3]."""
    G = [R[:, 0]]
    p = [torch.zeros_like(off[:, 0])]
    for j in range(1, len(parents)):
        q = parents[j]
        p.append(p[q] + (G[q] @ off[:, j, :, None])[..., 0])
        G.append(G[q] @ R[:, j])
    return torch.stack(p, 1), torch.stack(G, 1)


def augment_pairs(q, a, rr, o, W, hands, gen, parents, is_end, lhip, rhip, r2=None, o2=None):
    """New (Q', A') training pairs for f and g (the short takes overfit them): rotations
    mixed / perturbed as for r (augment_rotations), bone lengths varied at half the IK
    amount (global x[0.925, 1.075], per bone x[0.95, 1.05]), FK, re-faced; the anchor
    follows exactly: body joints = W Q' (the fixed correspondence), fingers moved
    rigidly with the source wrist and scaled with the forearm, which is what the
    procedural hand model does (fingers = wrist + s G_wrist (hand-frame positions)).
    W [B, 22, Js]: each frame's correspondence (TopoData.anchor_map); ``r2``/``o2``
    replace the sampled rotations / offsets (tests: identity -> (q, a))."""
    o2 = augment_bone_lengths(o, gen, amount=0.5) if o2 is None else o2
    r2 = augment_rotations(rr, gen, is_end, frac=1.0) if r2 is None else r2
    q2, G2 = fk_global(r2, o2, parents)
    Ry = _facing(q2, lhip, rhip)
    q2, G2 = torch.einsum("bij,bnj->bni", Ry, q2), Ry[:, None] @ G2
    _, G = fk_global(rr, o, parents)
    parts = [torch.einsum("bik,bkc->bic", W, q2)]
    for (w, e), first, aw in zip(hands, (22, 37), (20, 21)):
        s = (q2[:, w] - q2[:, e]).norm(dim=-1) / (q[:, w] - q[:, e]).norm(dim=-1).clamp_min(1e-6)
        rel = G2[:, w] @ G[:, w].transpose(-1, -2)
        fing = torch.einsum("bij,bnj->bni", rel, a[:, first:first + 15] - a[:, aw:aw + 1])
        parts.append(q2[:, w:w + 1] + s[:, None, None] * fing)
    return q2, torch.cat(parts, 1)


def _facing(Q: torch.Tensor, lhip: int, rhip: int) -> torch.Tensor:
    """R_y [B, 3, 3] that turns poses Q [B, J, 3] into the canonical facing (hips' axis along +X)."""
    a = Q[:, lhip] - Q[:, rhip]
    th = torch.atan2(-a[:, 2], a[:, 0])
    c, s = torch.cos(-th), torch.sin(-th)
    Ry = torch.zeros(Q.shape[0], 3, 3)
    Ry[:, 0, 0], Ry[:, 0, 2], Ry[:, 1, 1], Ry[:, 2, 0], Ry[:, 2, 2] = c, s, 1, -s, c
    return Ry


def refacing(R: torch.Tensor, Q: torch.Tensor, lhip: int, rhip: int):
    """Rotates poses (root rotation R[:, 0] and joints Q) about +Y into the canonical
    facing (normalise.py): hips' axis along +X."""
    Ry = _facing(Q, lhip, rhip)
    R = R.clone()
    R[:, 0] = Ry @ R[:, 0]
    return R, torch.einsum("bij,bnj->bni", Ry, Q)


def topology_stats(data: TopoData, gen: torch.Generator):
    Q, _, _, O = data.arrays("train")
    Qf = Q.reshape(len(Q), -1)
    o = torch.from_numpy(np.stack([c.offsets for c in data.clips if c.split == "train"]))
    o = o[torch.randint(0, len(o), (4096,), generator=gen)]
    oa = augment_bone_lengths(o, gen).reshape(4096, -1).numpy()
    return (Qf.mean(0), models.floor_std(Qf.std(0)), oa.mean(0), models.floor_std(oa.std(0), 1e-3))


# --------------------------------------------------------------------------- training


@dataclass
class TopoConfig:
    steps: int = 3000
    seconds: float = 0.0  # > 0: wall-clock budget, cosine lr over elapsed time (else ``steps``)
    batch: int = 256
    lr: float = 1e-3
    lambda_anchor: float = 1.0
    lambda_ik: float = 1.0
    lambda_rot: float = 10.0
    lambda_worst: float = 0.0  # weight of each frame's worst joint (Acc@X counts a frame by its worst joint)
    offset_aug: float = 1.0  # IK: bone-length augmentation amount (0: a glTF character's one fixed skeleton)
    offset_aug_deg: float = 0.0  # IK: bone directions varied too (augment_bone_lengths), for unseen subjects
    pose_aug: float = 0.5  # fraction of each IK batch with mixed / perturbed rotations (augment_rotations)
    fg_aug: float = 0.0  # fraction of each f/g batch replaced by augment_pairs (0: the shipped v1 modules)
    lambda_ae: float = 0.5
    ae_every: int = 4  # L_ae (a pass through the 2.8M-parameter core) on every n-th step only
    parts: str = "f,g,ik"  # any of f, g, ik ("f,g" trains f and g with L_to, L_from, L_ae)
    seed: int = 0
    width: int = 512
    ik_width: int = 512
    ik_bones: bool = False  # r's first layer trained on bone vectors (TopologyModule.enable_bone_inputs)
    rot_loss: str = "6d"  # IK rotation term on the raw 6D output ("6d") or on the rotation matrices ("matrix")
    ik_frame: str = ""  # r's outputs, "local" or "global" (TopologyModule.solve); a change starts r anew;
    # "": a new r's are global (round 7: better conditioned), an --init's stay as they are
    log_every: int = 50
    # "cuda" etc.: the networks and the losses run there; batches and their augmentation are drawn on the
    # CPU (one seeded generator, so a run draws the same batches on any device) and moved; both the
    # module and the core are back on the CPU when training returns.
    device: str = "cpu"


def train_topology(data: TopoData, core: models.Core, cfg: TopoConfig, model: Optional[TopologyModule] = None,
                   progress: bool = True):
    """Returns (model, history dict). The core is frozen."""
    from .train import seed_everything

    gen = seed_everything(cfg.seed, cfg.device)
    core.eval()
    for p in core.parameters():
        p.requires_grad_(False)
    if model is None:
        model = TopologyModule(data.joints, data.parents, cfg.width, cfg.ik_width)
        model.set_stats(*topology_stats(data, gen), core.pose_mean.numpy(), core.pose_std.numpy())
        if cfg.ik_bones:
            model.enable_bone_inputs(data.arrays("train")[0], keep_function=False)
        model.set_ik_global(cfg.ik_frame != "local")
    elif cfg.ik_frame and (cfg.ik_frame == "global") != model.ik_global:
        # r's outputs change meaning: it starts anew (f and g are kept)
        for lin in model.ik.layers:
            lin.reset_parameters()
        model.set_ik_global(cfg.ik_frame == "global")
        if cfg.ik_bones:
            model.enable_bone_inputs(data.arrays("train")[0], keep_function=False)
    elif cfg.ik_bones and not model.bone_inputs:
        model.enable_bone_inputs(data.arrays("train")[0])
    dev = torch.device(cfg.device)
    model.to(dev)
    core.to(dev)
    parts = set(cfg.parts.split(","))
    params = []
    for n in ("f", "g", "ik"):
        net = getattr(model, n)
        for p in net.parameters():
            p.requires_grad_(n in parts)
        if n in parts:
            params += list(net.parameters())
    opt = torch.optim.Adam(params, lr=cfg.lr)
    Q, A, R, O = (torch.from_numpy(x) for x in data.arrays("train"))
    is_end = torch.tensor([n.endswith("_end") for n in data.names])
    amap = data.anchor_map() if cfg.fg_aug > 0 else None
    hist = {"loss": [], "seconds": 0.0}
    t0 = time.time()
    steps, step, sched, bar = cfg.steps, 0, None, None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc=f"topology {data.convention}", dynamic_ncols=True)
    cm2 = 1e4
    timed = cfg.seconds > 0
    if not timed:
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1), eta_min=cfg.lr * 0.03)
    elif bar is not None:
        bar.total = None
    while (time.time() - t0 < cfg.seconds) if timed else (step < steps):
        if timed:
            frac = min(1.0, (time.time() - t0) / cfg.seconds)
            for gr in opt.param_groups:
                gr["lr"] = cfg.lr * (0.03 + 0.97 * 0.5 * (1 + np.cos(np.pi * frac)))
        idx = torch.randint(0, Q.shape[0], (min(cfg.batch, Q.shape[0]),), generator=gen)
        if 0 < data.extra_frames < Q.shape[0]:  # half of each batch from the convention's own motion
            own = Q.shape[0] - data.extra_frames
            idx[: idx.shape[0] // 2] = torch.randint(0, own, (idx.shape[0] // 2,), generator=gen)
        q, a, rr, o = Q[idx], A[idx], R[idx], O[idx]
        loss = torch.zeros((), device=dev)
        qf, af = q, a
        if amap is not None and ("f" in parts or "g" in parts):
            k = int(round(cfg.fg_aug * q.shape[0]))
            (Wt, wi), hands = amap
            q_aug, a_aug = augment_pairs(q[:k], a[:k], rr[:k], o[:k], Wt[wi[idx[:k]]], hands, gen, data.parents,
                                         is_end, data.lhip, data.rhip)
            qf, af = torch.cat([q_aug, q[k:]]), torch.cat([a_aug, a[k:]])
        qf, af = qf.to(dev), af.to(dev)
        if "f" in parts:
            loss = loss + cfg.lambda_anchor * cm2 * ((model.to_anchor(qf) - af) ** 2).mean()
        if "g" in parts:
            loss = loss + cfg.lambda_anchor * cm2 * ((model.from_anchor(af) - qf) ** 2).mean()
        if ("f" in parts or "g" in parts) and step % cfg.ae_every == 0:
            rec = core(model.to_anchor(qf))[0]
            loss = loss + cfg.lambda_ae * cm2 * ((model.from_anchor(rec) - qf) ** 2).mean()
        if "ik" in parts:
            if cfg.offset_aug > 0 or cfg.offset_aug_deg > 0:
                o2 = augment_bone_lengths(o, gen, amount=cfg.offset_aug, direction_deg=cfg.offset_aug_deg)
            else:
                o2 = o.clone()
            half = o.shape[0] // 2  # half the batch keeps the captured proportions
            o2[:half] = o[:half]
            if cfg.pose_aug > 0:
                rr = augment_rotations(rr, gen, is_end, frac=cfg.pose_aug)
            q2 = fk_torch(rr, o2, data.parents)
            if cfg.pose_aug > 0:
                rr, q2 = refacing(rr, q2, data.lhip, data.rhip)
            rr, q2, o2 = rr.to(dev), q2.to(dev), o2.to(dev)
            r6 = rr[..., :, :2].transpose(-1, -2).reshape(rr.shape[0], rr.shape[1], 6)
            p6, Rp, pos = model.solve(q2, o2)
            se = ((pos - q2) ** 2).sum(-1)  # [B, J] squared joint errors
            l_rot = ((Rp - rr) ** 2).mean() if cfg.rot_loss == "matrix" else ((p6 - r6) ** 2).mean()
            l_ik = cm2 * se.mean() / 3 + cfg.lambda_rot * l_rot
            if cfg.lambda_worst > 0:
                l_ik = l_ik + cfg.lambda_worst * cm2 * se.max(-1).values.mean()
            loss = loss + cfg.lambda_ik * l_ik
        opt.zero_grad()
        loss.backward()
        opt.step()
        if sched is not None:
            sched.step()
        hist["loss"].append(float(loss))
        step += 1
        if bar is not None:
            bar.update(1)
            if step % cfg.log_every == 0:
                bar.set_postfix(loss=f"{float(loss):.3f}")
    if bar is not None:
        bar.close()
    hist["seconds"] = time.time() - t0
    hist["steps"] = step
    model.cpu()
    core.cpu()
    return model, hist


# --------------------------------------------------------------------------- evaluation


HUMAN_HEIGHT_M = 1.70  # eval's body-height-normalised IK figures (mpjpe_cm_170cm, acc5_170cm)


def rest_height(off: torch.Tensor, parents: Sequence[int]) -> torch.Tensor:
    """Height [B] of the rest pose (identity rotations) of offsets [B, J, 3]: highest joint minus lowest."""
    y = fk_torch(torch.eye(3).expand(*off.shape[:2], 3, 3), off, parents)[..., 1]
    return y.max(-1).values - y.min(-1).values


def rotation_error_deg(Ra: torch.Tensor, Rb: torch.Tensor) -> torch.Tensor:
    """Angle of Ra^T Rb in degrees, [...] from rotation matrices [..., 3, 3]."""
    c = (torch.einsum("...ik,...ik->...", Ra, Rb) - 1) / 2  # trace(Ra^T Rb) = sum of elementwise products
    return torch.rad2deg(torch.acos(c.clamp(-1.0, 1.0)))


@torch.no_grad()
def eval_topology(model: TopologyModule, data: TopoData, core: Optional[models.Core] = None,
                  split: str = "test") -> dict:
    """IK: r on the held-out normalised joints with the take's own offsets, FK, error
    per joint (all Js joints incl. End Sites; the root is 0 by construction);
    accuracy at X cm = fraction of frames whose worst joint is within X cm; the
    rotations against the captured ones (``rot_err_deg``: mean angle over joints and
    frames, End Sites left out; ``rot_over90``: the fraction more than 90 deg off), and
    the position figures on a body of 1.70 m (``mpjpe_cm_170cm``, ``acc5_170cm``; ``height_m``
    the mean rest height). Also f (anchor MPJPE, 52 joints), g (skeleton MPJPE) and, with a core,
    g(core(f(Q))) (the full autoencoding loop)."""
    model.eval()
    Q, A, R, O = (torch.from_numpy(x) for x in data.arrays(split))
    out = {"split": split, "frames": int(Q.shape[0])}
    if Q.shape[0] == 0:
        return out
    e, ef, eg, eae, rot, height = [], [], [], [], [], []
    is_end = torch.tensor([n.endswith("_end") for n in data.names])  # End Sites: no rotation of their own
    for i in range(0, Q.shape[0], 2048):
        q, a, o = Q[i:i + 2048], A[i:i + 2048], O[i:i + 2048]
        _, Rp, pos = model.solve(q, o)
        e.append((pos - q).norm(dim=-1))
        height.append(rest_height(o, data.parents))
        rot.append(rotation_error_deg(Rp, R[i:i + 2048])[:, ~is_end])
        ef.append((model.to_anchor(q) - a).norm(dim=-1).mean(-1))
        eg.append((model.from_anchor(a) - q).norm(dim=-1).mean(-1))
        if core is not None:
            eae.append((model.from_anchor(core(model.to_anchor(q))[0]) - q).norm(dim=-1).mean(-1))
    err = torch.cat(e) * 100  # cm [N, J]
    worst = err.max(-1).values
    out["ik"] = {"mpjpe_cm": float(err.mean()), "acc10": float((worst <= 10).float().mean()),
                 "acc5": float((worst <= 5).float().mean()), "acc1": float((worst <= 1).float().mean()),
                 "frames": int(err.shape[0])}
    # The same errors as on a body of 1.70 m (the paper's human figures; the Robot is 3.0 m tall, so the
    # same angular precision gives it 1.8x the centimetres): each frame scaled by 1.70 / its rest height.
    h = torch.cat(height)
    to170 = HUMAN_HEIGHT_M / h  # [N]
    out["ik"]["height_m"] = float(h.mean())
    out["ik"]["mpjpe_cm_170cm"] = float((err * to170[:, None]).mean())
    out["ik"]["acc5_170cm"] = float((worst * to170 <= 5).float().mean())
    ang = torch.cat(rot)  # the joints leave twists free: the rotations are measured apart
    out["ik"]["rot_err_deg"] = float(ang.mean())
    out["ik"]["rot_over90"] = float((ang > 90).float().mean())
    out["f_anchor_mpjpe_cm"] = float(torch.cat(ef).mean() * 100)
    out["g_mpjpe_cm"] = float(torch.cat(eg).mean() * 100)
    if eae:
        out["ae_loop_mpjpe_cm"] = float(torch.cat(eae).mean() * 100)
    model.train()
    return out


# --------------------------------------------------------------------------- checkpoints


def save(model: TopologyModule, data: TopoData, path: str, core_id: int, extra: Optional[dict] = None):
    os.makedirs(os.path.dirname(os.path.abspath(path)) or ".", exist_ok=True)
    meta = {"convention": data.convention, "names": data.names, "parents": data.parents,
            "skel_offsets": data.skel_offsets, "anchor_offsets": data.anchor_offsets, "root": data.root,
            "lhip": data.lhip, "rhip": data.rhip, "root_height": data.root_height}
    torch.save({"state": model.state_dict(), "meta": meta, "core_id": core_id,
                "width": model.f.layers[0].out_features, "ik_width": model.ik.layers[0].out_features,
                "bone_inputs": model.bone_inputs,
                **(extra or {})}, path + ".tmp")
    os.replace(path + ".tmp", path)


def load(path: str):
    """(model, TopoData without clips, checkpoint dict)."""
    ck = torch.load(path, map_location="cpu")
    m = ck["meta"]
    data = TopoData(m["convention"], m["names"], m["parents"], m["skel_offsets"], m["anchor_offsets"], m["root"],
                    m["lhip"], m["rhip"], m["root_height"])
    model = TopologyModule(len(m["names"]), m["parents"], ck["width"], ck["ik_width"])
    if ck.get("bone_inputs"):
        J3 = 3 * len(m["names"])
        model._set_bone_map(torch.zeros(J3, J3), torch.zeros(J3))
    state = dict(ck["state"])
    state.setdefault("ik_frame_global", torch.zeros((), dtype=torch.bool))  # checkpoints before the option
    model.load_state_dict(state)
    return model, data, ck
