"""Topology modules: data, FK identity, tiny training, export + golden round trip."""
import os

import numpy as np
import pytest
import torch

from conftest import DATA
from upe_train import anchor, export, models, topology, train
from upe_train.rotations import matrix_from_6d_torch

M21 = os.path.join(DATA, "cmu_mocap/m21_reduced_60fps")
FAIR = os.path.join(DATA, "fair_animated_drawings/fair1")


@pytest.fixture(scope="module")
def fair():
    return topology.load_dirs([FAIR], progress=False)


def test_load_and_fk_reproduces_normalised_joints(fair):
    d = fair
    assert d.convention == "fair" and d.names[d.lhip] == "LeftUpLeg" and d.names[d.rhip] == "RightUpLeg"
    assert d.joints == anchor.SOURCE_JOINT_COUNTS["fair"] + sum(n.endswith("_end") for n in d.names)
    assert {c.split for c in d.clips} >= {"train", "test"}
    Q, A, R, O = d.arrays("train")
    pos = topology.fk_torch(torch.from_numpy(R[:64]), torch.from_numpy(O[:64]), d.parents)
    assert float((pos - torch.from_numpy(Q[:64])).abs().max()) < 1e-4
    # hips on the x axis, facing +Z: the left hip has x > 0 and z == 0 relative to the right one
    a = Q[:, d.lhip] - Q[:, d.rhip]
    assert np.all(a[:, 0] > 0) and np.abs(a[:, 2]).max() < 1e-5
    assert np.abs(Q[:, 0]).max() < 1e-6 and np.abs(A[:, 0]).max() < 1e-6


def test_extra_motion_adds_transferred_training_takes_only(fair):
    """--extra-motion: m21's *training* takes transferred onto the FAIR skeleton join the
    training split; the test split stays FAIR's own, and the transferred poses are
    consistent (FK of their rotations = their normalised joints, no NaN)."""
    d = topology.load_dirs([FAIR], progress=False, extra_dirs=[M21])
    own_train = fair.arrays("train")[0].shape[0]
    m21_train = topology.load_dirs([M21], progress=False).arrays("train")[0].shape[0]
    assert d.arrays("train")[0].shape[0] == own_train + m21_train
    assert d.extra_frames == m21_train  # train_topology draws half of each batch from the rest
    assert np.array_equal(d.arrays("test")[0], fair.arrays("test")[0])
    assert all(c.split == "train" for c in d.clips[len(fair.clips):])
    Q, A, R, O = (x[own_train:] for x in d.arrays("train"))
    assert np.isfinite(Q).all() and np.isfinite(A).all()
    idx = np.linspace(0, len(Q) - 1, 64).astype(int)
    pos = topology.fk_torch(torch.from_numpy(R[idx]), torch.from_numpy(O[idx]), d.parents)
    assert float((pos - torch.from_numpy(Q[idx])).abs().max()) < 1e-4
    # The MotionBuilder skeleton has zero-length bones (nothing to aim): still finite.
    mb = topology.load_dirs([os.path.join(DATA, "cmu_mocap/mb_friendly_2010")], progress=False, extra_dirs=[M21])
    assert all(np.isfinite(x).all() for x in mb.arrays("train"))


def test_minutes_caps_training_data():
    d = topology.load_dirs([M21], progress=False, minutes=0.5)
    assert d.arrays("train")[0].shape[0] == 900
    assert d.arrays("test")[0].shape[0] > 0


def test_tiny_topology_training_export_and_golden(fair, tmp_path):
    torch.manual_seed(0)
    core = models.Core(width=48)
    P = fair.arrays("train")[1][:512]
    core.set_stats(*train.core_stats(P, np.broadcast_to(fair.anchor_offsets, P.shape).astype(np.float32),
                                     torch.Generator().manual_seed(0)))
    cfg = topology.TopoConfig(steps=25, width=32, ik_width=32, batch=64, seed=1)
    m, h = topology.train_topology(fair, core, cfg, progress=False)
    m2, h2 = topology.train_topology(fair, core, cfg, progress=False)
    assert h["loss"] == h2["loss"] and h["loss"][-1] < h["loss"][0]
    r = topology.eval_topology(m, fair, core)
    assert set(r["ik"]) == {"mpjpe_cm", "acc10", "acc5", "acc1", "frames", "rot_err_deg", "rot_over90", "height_m",
                            "mpjpe_cm_170cm", "acc5_170cm"}
    assert r["ik"]["frames"] > 0 and 0 <= r["ik"]["rot_over90"] <= 1 and 0 <= r["ik"]["rot_err_deg"] <= 180
    # parts trainable alone: ik only leaves f and g untouched
    f0 = m.f.layers[0].weight.clone()
    topology.train_topology(fair, core, topology.TopoConfig(steps=3, parts="ik", batch=16), model=m, progress=False)
    assert torch.equal(f0, m.f.layers[0].weight)
    cp, mp, gp = (str(tmp_path / n) for n in ("core.upew", "fair.upew", "fair_golden.upew"))
    cid = export.export_core(core, cp)
    export.export_topology(m, fair, mp, cid, dtype="bf16")
    back, meta, wf = export.load_topology_file(mp)
    assert wf.core_id == cid and wf.module_kind == "topology" and wf.skeleton["names"] == fair.names
    assert wf.values["topology.end_sites"] == "included" and len(export.upe_weights.mlp_layers(wf, "ik")) == 5
    world = fair.clips[0].world[10:14].astype(np.float64)
    export.write_golden(cp, mp, world, gp)
    g = export.upe_weights.read(gp)
    assert g.module_kind == "golden" and g.core_id == cid
    Js = fair.joints
    assert g.tensors["golden.r6"].shape == (4, Js * 6) and g.tensors["golden.z"].shape == (4, 256)
    # re-run the stages from the files with numpy-free torch code paths
    q = torch.from_numpy(g.tensors["golden.joints"]).view(4, Js, 3)
    with torch.no_grad():
        A = back.to_anchor(q)
        assert torch.allclose(A.reshape(4, -1), torch.from_numpy(g.tensors["golden.anchor"]), atol=1e-5)
        O = torch.from_numpy(g.tensors["golden.ik_offsets"]).view(1, Js, 3).expand(4, -1, -1)
        assert back.ik_global and m.ik_global  # a new r's rotations are global, and the file says so
        fk = topology.fk_torch(back.local_rotations(back.ik6(torch.from_numpy(g.tensors["golden.g"]).view(4, Js, 3), O)),
                               O, meta.parents)
    assert torch.allclose(fk.reshape(4, -1), torch.from_numpy(g.tensors["golden.fk"]), atol=1e-5)


def test_preset_pseudo_hip_and_tiny_training(fair, tmp_path):
    from upe_train import presets

    A = fair.arrays("train")[1][:256]
    O = np.broadcast_to(fair.anchor_offsets, A.shape).astype(np.float32).copy()
    x = presets.pseudo_hip(torch.from_numpy(A), list(anchor.NAMES))
    sw = np.linalg.norm(A[:, 16] - A[:, 17], axis=-1)
    hw = (x[:, 1] - x[:, 2]).norm(dim=-1).numpy()
    assert np.allclose(hw, sw, atol=1e-5) and float(x[:, 0].abs().max()) < 1e-6
    assert float(x[:, 1, 2].abs().max()) < 1e-5 and float(x[:, 1, 0].min()) > 0  # facing kept canonical
    core = models.Core(width=32)
    m, h = presets.train_preset("thumb_index", A, O, core, steps=20, width=32, progress=False)
    assert len(m.names) == 34 and h["loss"][-1] < h["loss"][0]
    export.export_preset(m, str(tmp_path / "p.upew"), 7, dtype="bf16")
    f = export.upe_weights.read(str(tmp_path / "p.upew"))
    assert f.module_kind == "preset" and f.skeleton["names"][22] == "left_index1" and f.core_id == 7


def test_asf_amc_matches_bvh_of_the_same_take():
    from upe_train import asf, bvh

    a = asf.load(os.path.join(DATA, "cmu_mocap/asf_amc/01.asf"), os.path.join(DATA, "cmu_mocap/asf_amc/01_01.amc"),
                 fps=None)
    b = bvh.load(os.path.join(DATA, "cmu_mocap/mb_friendly_2010/01_01.bvh"), fps=None)
    assert anchor.identify(a.skeleton.names) == "asf" and a.skeleton.names[6] == "ltoes_end"
    n = min(a.frame_count, b.frame_count)
    pa, _ = bvh.fk(a)
    pb, _ = bvh.fk(b)
    for x, y in (("root", "Hips"), ("lfemur", "LeftUpLeg"), ("rfoot", "RightFoot"), ("ltoes", "LeftToeBase")):
        assert np.abs(pa[:n, a.skeleton.names.index(x)] - pb[:n, b.skeleton.names.index(y)]).max() < 1e-4
    for x, y in (("thorax", "Spine1"), ("lhumerus", "LeftArm"), ("rwrist", "RightHand")):
        assert np.abs(a.rotations[:n, a.skeleton.names.index(x)] - b.rotations[:n, b.skeleton.names.index(y)]).max() < 1e-4


@pytest.mark.parametrize("frame", ["local", "global"])
def test_contract_reference_reproduces_golden(fair, tmp_path, frame):
    """The numpy reference of MODULE_CONTRACT.md (no torch models) matches the golden file, for r's
    rotations local or in the normalised frame (KVAL ik.frame)."""
    from upe_train import contract_ref
    from upe_train.export import upe_weights

    torch.manual_seed(0)
    core = models.Core(width=40)
    P = fair.arrays("train")[1][:512]
    core.set_stats(*train.core_stats(P, np.broadcast_to(fair.anchor_offsets, P.shape).astype(np.float32),
                                     torch.Generator().manual_seed(0)))
    m, _ = topology.train_topology(fair, core, topology.TopoConfig(steps=3, width=24, ik_width=24, batch=32,
                                                                   ik_frame=frame), progress=False)
    cp, mp, gp = (str(tmp_path / n) for n in ("c.upew", "m.upew", "g.upew"))
    cid = export.export_core(core, cp, dtype="bf16")
    export.export_topology(m, fair, mp, cid, dtype="bf16")
    export.write_golden(cp, mp, fair.clips[-1].world[:4].astype(np.float64), gp)
    assert upe_weights.read(mp).values["ik.frame"] == frame
    assert contract_ref.check(cp, mp, gp) < 1e-4
    g = upe_weights.read(gp).tensors
    N, off = len(g["golden.r6"]), torch.from_numpy(g["golden.ik_offsets"].reshape(1, -1, 3)).expand(4, -1, -1)
    raw = topology.fk_torch(matrix_from_6d_torch(torch.from_numpy(g["golden.r6"]).view(N, -1, 6)), off, fair.parents)
    differs = float((raw.reshape(N, -1) - torch.from_numpy(g["golden.fk"])).abs().max()) > 1e-3
    assert differs == (frame == "global")  # the frame was applied, not ignored by both sides


def test_worst_joint_term_lowers_the_worst_joint_error(fair):
    """lambda_worst adds each frame's worst joint to L_ik (Acc@X counts a frame by its worst
    joint): a tiny r continued with it ends with a lower mean worst-joint error than the
    same r continued without it (round 4 of train_all.sh uses it that way)."""
    import copy

    core = models.Core(width=16)
    Q, _, _, O = (torch.from_numpy(x) for x in fair.arrays("train"))

    def cfg(lam):
        return topology.TopoConfig(steps=600, width=16, ik_width=64, batch=128, seed=2, parts="ik", pose_aug=0.0,
                                   lambda_worst=lam)

    base, _ = topology.train_topology(fair, core, cfg(0.0), progress=False)

    def worst_cm(lam):
        m, _ = topology.train_topology(fair, core, cfg(lam), model=copy.deepcopy(base), progress=False)
        with torch.no_grad():
            _, _, pos = m.solve(Q, O)
        return float((pos - Q).norm(dim=-1).max(-1).values.mean() * 100)

    plain, worst = worst_cm(0.0), worst_cm(1.0)
    print(f"mean worst-joint error: {plain:.2f} cm continued without the term, {worst:.2f} cm with it")
    assert worst < 0.95 * plain  # measured 7.57 vs 8.24 cm


def test_offset_direction_augmentation_turns_bones_and_keeps_their_lengths(fair):
    """augment_bone_lengths(direction_deg=D): the same lengths as without it (same draws), each
    bone turned by about D degrees; zero offsets (the root) stay zero."""
    O = torch.from_numpy(fair.arrays("train")[3][:256])
    plain = topology.augment_bone_lengths(O, torch.Generator().manual_seed(3))
    turned = topology.augment_bone_lengths(O, torch.Generator().manual_seed(3), direction_deg=8.0)
    assert torch.allclose(plain.norm(dim=-1), turned.norm(dim=-1), atol=1e-6)
    n = plain.norm(dim=-1)
    ok = n > 1e-3
    cos = (plain * turned).sum(-1)[ok] / (n[ok] ** 2)
    ang = torch.rad2deg(torch.acos(cos.clamp(-1, 1)))
    # A bone turns by the part of the rotation vector across it: 2D N(0, 8 deg), Rayleigh, mean
    # 8 sqrt(pi / 2) = 10.0 deg (rotations about the bone itself leave it in place).
    assert 9.0 < float(ang.mean()) < 11.0
    assert float(turned[:, 0].abs().max()) == 0.0


def test_bone_vector_inputs_keep_the_function_and_fold_into_the_exported_file(fair, tmp_path):
    """TopoConfig.ik_bones: switching a trained r to bone-vector inputs leaves its output as it was,
    a few steps train it in that form, and the exported file (the contract's joint input) computes
    what the checkpoint computes; the checkpoint round trip keeps the map."""
    core = models.Core(width=16)
    Q, _, _, O = (torch.from_numpy(x) for x in fair.arrays("test"))
    cfg = topology.TopoConfig(steps=20, width=16, ik_width=32, batch=64, seed=4, parts="ik")
    m, _ = topology.train_topology(fair, core, cfg, progress=False)
    with torch.no_grad():
        before = m.ik6(Q, O)
        m.enable_bone_inputs(fair.arrays("train")[0])
        assert m.bone_inputs
        assert float((m.ik6(Q, O) - before).abs().max()) < 1e-4 * float(before.abs().max())
    w0 = m.ik.layers[0].weight.clone()
    topology.train_topology(fair, core, topology.TopoConfig(steps=5, parts="ik", batch=16, ik_bones=True), model=m,
                            progress=False)
    assert not torch.equal(w0, m.ik.layers[0].weight)
    cid = export.export_core(core, str(tmp_path / "core.upew"))
    export.export_topology(m, fair, str(tmp_path / "fair.upew"), cid)
    back, _, _ = export.load_topology_file(str(tmp_path / "fair.upew"))
    assert not back.bone_inputs
    with torch.no_grad():
        ref = m.ik6(Q, O)
        assert float((back.ik6(Q, O) - ref).abs().max()) < 1e-4 * float(ref.abs().max())
    topology.save(m, fair, str(tmp_path / "fair.pt"), cid)
    again, _, _ = topology.load(str(tmp_path / "fair.pt"))
    with torch.no_grad():
        assert again.bone_inputs and torch.equal(again.ik6(Q, O), ref)


def test_rotation_error_is_the_angle_between_rotations():
    """eval's rot_err_deg: the angle of Ra^T Rb, against rotations of known angle about random
    axes composed onto random rotations (0 and 180 degrees included)."""
    from upe_train.rotations import quat_to_matrix

    rng = np.random.default_rng(5)
    q = rng.normal(size=(64, 4))
    Ra = quat_to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))
    axis = rng.normal(size=(64, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    ang = np.linspace(0.0, 180.0, 64)
    h = np.deg2rad(ang) / 2
    turn = quat_to_matrix(np.concatenate([np.cos(h)[:, None], np.sin(h)[:, None] * axis], 1))
    got = topology.rotation_error_deg(torch.from_numpy(Ra), torch.from_numpy(Ra @ turn))
    assert np.allclose(got.numpy(), ang, atol=1e-4)


def test_rotation_term_on_the_matrices_gets_the_rotations_the_joints_leave_free(fair):
    """Joint positions leave a bone's twist free: r trained on them with the raw-6D term at its
    default weight gets the positions and not the rotations; with the term on the rotation
    matrices weighted up (round 6's first pass in train_all.sh) it gets the captured rotations."""
    core = models.Core(width=16)

    def cfg(**kw):
        return topology.TopoConfig(steps=400, width=16, ik_width=64, batch=128, seed=2, parts="ik", pose_aug=0.0, **kw)

    plain, _ = topology.train_topology(fair, core, cfg(), progress=False)
    first, _ = topology.train_topology(fair, core, cfg(rot_loss="matrix", lambda_rot=1000.0), progress=False)
    a, b = (topology.eval_topology(m, fair, split="train")["ik"] for m in (plain, first))
    print(f"rotation error: {a['rot_err_deg']:.1f} deg (6D term), {b['rot_err_deg']:.1f} deg (matrix term x1000)")
    assert b["rot_err_deg"] < 0.5 * a["rot_err_deg"]


def test_rest_height_and_the_figures_on_a_170cm_body(fair):
    """eval's height-normalised IK figures: the rest height is the y extent of the rest pose
    (conventions.rest_positions, an independent FK), and scales with the offsets."""
    from upe_train import conventions

    O = torch.from_numpy(fair.arrays("test")[3][:4])
    y = conventions.rest_positions(fair.parents, O[0].double().numpy())[:, 1]
    h = topology.rest_height(O, fair.parents)
    assert np.allclose(h.numpy(), y.max() - y.min(), atol=1e-5) and 1.0 < float(h[0]) < 2.2
    assert torch.allclose(topology.rest_height(2 * O, fair.parents), 2 * h)
    m, _ = topology.train_topology(fair, models.Core(width=16), topology.TopoConfig(
        steps=2, width=16, ik_width=32, batch=32, parts="ik"), progress=False)
    ik = topology.eval_topology(m, fair)["ik"]
    assert ik["height_m"] == pytest.approx(float(h[0]), rel=1e-4)  # one subject: one height
    assert ik["mpjpe_cm_170cm"] == pytest.approx(ik["mpjpe_cm"] * 1.70 / ik["height_m"], rel=1e-4)


def test_local_rotations_from_rotations_in_the_root_frame(fair):
    """--ik-frame global: r's rotations in the normalised frame become the local ones the file's
    consumers expect (R_j = G_parent^T G_j), the inverse of FK's composition."""
    Q, A, R, O = (torch.from_numpy(x[:64]) for x in fair.arrays("train"))
    _, G = topology.fk_global(R, O, fair.parents)
    assert float((topology.local_from_global(G, fair.parents) - R).abs().max()) < 1e-5
    m = topology.TopologyModule(fair.joints, fair.parents, width=16, ik_width=32)
    m.set_ik_global(True)
    r6, Rl, pos = m.solve(Q, O)
    Gm = matrix_from_6d_torch(r6)  # what r said, in the root frame
    assert torch.allclose(topology.fk_global(Rl, O, fair.parents)[1], Gm, atol=1e-5)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device (--device cuda)")
def test_cuda_training_follows_the_cpu_run(fair, tmp_path):
    """--device cuda: the same seeded batches as on the CPU (drawn there), the networks on the GPU; the
    losses follow the CPU run's and every trainer hands back CPU modules that save and load anywhere."""
    from upe_train import presets

    A = fair.arrays("train")[1][:512]
    O = np.broadcast_to(fair.anchor_offsets, A.shape).astype(np.float32).copy()
    losses = {}
    for dev in ("cpu", "cuda"):
        core, hc = train.train_core(A, O, train.CoreConfig(steps=20, batch=64, width=64, seed=3, lambda_dis=1.0,
                                                           device=dev, balance_clusters=4), progress=False)
        cfg = topology.TopoConfig(steps=20, width=32, ik_width=32, batch=64, seed=1, fg_aug=0.5, device=dev)
        m, ht = topology.train_topology(fair, core, cfg, progress=False)
        p, hp = presets.train_preset("body", A, O, core, steps=20, width=32, progress=False, device=dev)
        assert all(t.device.type == "cpu" for net in (core, m, p) for t in net.state_dict().values())
        train.save_core(core, str(tmp_path / f"core_{dev}.pt"))
        losses[dev] = (hc.loss, ht["loss"], hp["loss"])
    for cpu, gpu in zip(*losses.values()):
        assert np.allclose(cpu, gpu, rtol=2e-3, atol=1e-7), (cpu, gpu)
    assert torch.load(str(tmp_path / "core_cuda.pt"))["state"]["encoder.layers.0.weight"].device.type == "cpu"
