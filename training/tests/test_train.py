import os

import numpy as np
import torch

from conftest import DATA
from upe_train import anchor, bvh, dataset, export, mapping, models, normalise, train


def _poses():
    m = bvh.load(os.path.join(DATA, "cmu_mocap/m21_reduced_60fps/kick.bvh"))
    c = mapping.to_anchor(m, 5)
    Q, _, _ = normalise.normalise(c.positions)
    P = np.concatenate([Q, dataset.mirror_pose(Q)]).astype(np.float32)
    O = np.broadcast_to(c.offsets, P.shape).astype(np.float32).copy()
    return P, O


def test_rebuild_exact_for_own_offsets():
    P, O = _poses()
    p = torch.from_numpy(P[:8])
    assert torch.allclose(models.rebuild(p, torch.from_numpy(O[:8])), p, atol=2e-3)
    r = models.rebuild(p, 2 * torch.from_numpy(O[:8]))
    assert torch.allclose(r, 2 * models.rebuild(p, torch.from_numpy(O[:8])), atol=1e-5)


def test_tiny_core_training_loss_decreases_and_is_deterministic():
    P, O = _poses()
    cfg = train.CoreConfig(steps=40, batch=64, width=128, seed=3, lr=2e-3)
    _, h = train.train_core(P, O, cfg, progress=False)
    _, h2 = train.train_core(P, O, cfg, progress=False)
    assert np.mean(h.loss[-5:]) < 0.5 * np.mean(h.loss[:5])
    assert h.loss == h2.loss


def test_export_round_trip(tmp_path):
    P, _ = _poses()
    torch.manual_seed(0)
    m = models.Core(width=64)
    path = str(tmp_path / "core.upew")
    cid = export.export_core(m, path)
    f = export.upe_weights.read(path)
    assert f.core_id == cid and f.module_kind == "core" and f.skeleton["names"] == anchor.NAMES
    layers = export.upe_weights.mlp_layers(f, "encoder")
    assert [w.shape for w, *_ in layers] == [(64, 156), (64, 64), (64, 64), (288, 64)]
    back = export.load_core(path)
    x = torch.from_numpy(P[:16])
    with torch.no_grad():
        a, b = m(x)[0], back(x)[0]
    assert torch.equal(a, b)
    assert set(f.norms) >= {"encoder.input_mean", "pose_decoder.output_std", "offset_proj.input_mean"}


def test_lambda_dis_trains_the_encoder_on_unseen_shapes():
    """L_dis encodes poses rebuilt under augmented shapes: continuing a tiny core with it must
    lower the disentanglement error (evaluate.disentanglement) against continuing without it."""
    from upe_train import evaluate

    P, O = _poses()
    base, _ = train.train_core(P, O, train.CoreConfig(steps=300, batch=64, width=128, seed=1, lr=2e-3),
                               progress=False)
    errs = {}
    for lam in (0.0, 1.0):
        m = models.Core(width=128)
        m.load_state_dict(base.state_dict())
        cfg = train.CoreConfig(steps=300, batch=64, width=128, seed=2, lr=1e-3, lambda_dis=lam)
        m, _ = train.train_core(P, O, cfg, progress=False, model=m)
        errs[lam] = evaluate.disentanglement(m, P, O, pose_clusters=4, per_cluster=16, shape_clusters=4)[
            "disentanglement_cm"]
    assert errs[1.0] < 0.75 * errs[0.0], errs  # measured here: 2.1 vs 4.0 cm


def test_disentanglement_counts_scaled_down_and_balanced():
    """The scaled-down protocol draws each pose once, at most per_cluster from a cluster; the
    balanced one draws exactly per_cluster from every cluster, repeating poses in small ones."""
    from upe_train import evaluate

    P, O = _poses()
    P, O = P[:200], O[:200]
    core = models.Core(width=16)
    core.set_stats(*train.core_stats(P, O, torch.Generator().manual_seed(0)))
    a = evaluate.disentanglement(core, P, O, pose_clusters=16, per_cluster=32, shape_clusters=4)
    b = evaluate.disentanglement(core, P, O, pose_clusters=16, per_cluster=32, shape_clusters=4, balanced=True)
    pa, pb = a["disentanglement_protocol"], b["disentanglement_protocol"]
    assert pa["pose_clusters"] == 200 // 32 and pa["poses"] == pa["distinct_poses"] <= 200
    assert pb["pose_clusters"] == 16 and pb["poses"] == 16 * 32 and pb["distinct_poses"] < pb["poses"]
    assert np.isfinite(a["disentanglement_cm"]) and np.isfinite(b["disentanglement_cm"])


def test_eval_update_replaces_only_what_was_measured():
    from upe_train import evaluate

    old = {"ae": {"reconstruction_cm": 0.7}, "topology": {"fair": {"ik": 1}, "daz": {"ik": 2}},
           "retarget": {"a->b": 1.2}}
    new = {"topology": {"fair": {"ik": 0.8}, "Robot": {"ik": 1.9}}}
    got = evaluate.update_results(old, new)
    assert got == {"ae": {"reconstruction_cm": 0.7}, "topology": {"fair": {"ik": 0.8}, "daz": {"ik": 2}, "Robot": {"ik": 1.9}},
                   "retarget": {"a->b": 1.2}}
    assert old["topology"]["fair"] == {"ik": 1}  # the input is not modified


def test_kmeans_nearest_matches_brute_force():
    from upe_train import evaluate

    rng = np.random.default_rng(0)
    X, C = rng.normal(size=(5000, 12)), rng.normal(size=(7, 12))
    brute = ((X[:, None] - C[None]) ** 2).sum(-1).argmin(1)
    assert np.array_equal(evaluate.nearest(X, C, chunk=333), brute)


def test_balanced_batches_draw_every_cluster_alike():
    """--balance-clusters: half of each batch is uniform over poses, half uniform over k-means clusters;
    a cluster of 10 poses beside one of 990 then fills about a quarter of all draws (1/2 * 1/2 + 1%)."""
    rng = np.random.default_rng(0)
    P = np.concatenate([rng.normal(0, 0.01, (990, 52, 3)), rng.normal(5, 0.01, (10, 52, 3))]).astype(np.float32)
    draw = train.batch_sampler(P, 200, 2, torch.Generator().manual_seed(0), seed=0)
    idx = torch.cat([draw() for _ in range(200)])
    assert idx.shape == (40000,) and int(idx.min()) >= 0 and int(idx.max()) < 1000
    rare = float((idx >= 990).double().mean())
    assert 0.24 < rare < 0.28, rare
    uniform = train.batch_sampler(P, 200, 0, torch.Generator().manual_seed(0), seed=0)
    assert float((torch.cat([uniform() for _ in range(200)]) >= 990).double().mean()) < 0.02
