import os

import numpy as np

from conftest import DATA
from upe_train import anchor, bvh, dataset, handmodel, mapping, normalise
from upe_train.rotations import yaw_rotation


def test_anchor_tables():
    assert len(anchor.NAMES) == len(anchor.PARENTS) == 52
    assert all(p < j for j, p in enumerate(anchor.PARENTS))
    assert np.allclose(anchor.REST_OFFSETS[:22], anchor.SMPL_BODY_OFFSETS)
    assert sorted(anchor.MIRROR) == list(range(52)) and all(anchor.MIRROR[anchor.MIRROR[j]] == j for j in range(52))
    p = anchor.rest_positions()
    assert np.allclose(p[anchor.MIRROR][22:, 0], -p[22:, 0], atol=0.02)  # hands mirror the SMPL wrists


def test_correspondence_shapes():
    for rel in ["cmu_mocap/mb_friendly_2010/walk_trial_unidentified.bvh", "cmu_mocap/max_friendly/131_01.bvh",
                "cmu_mocap/daz_friendly_eunhoj/85_02.bvh", "cmu_mocap/m21_reduced_60fps/walk.bvh",
                "fair_animated_drawings/fair1/dab.bvh"]:
        m = bvh.load(os.path.join(DATA, rel))
        c = mapping.to_anchor(m, 7)
        assert c.weights.shape == (22, m.skeleton.joint_count)
        assert np.allclose(c.weights.sum(1), 1.0) and np.all(c.weights >= 0)
        assert c.positions.shape == (m.frame_count, 52, 3) and np.all(np.isfinite(c.positions))
        L = np.linalg.norm(c.positions[:, 1:] - c.positions[:, anchor.PARENTS[1:]], axis=-1)
        assert L.std(0).max() < 0.02  # bones are (nearly) rigid
        fingers = np.linalg.norm(c.positions[:, 22:37] - c.positions[:, 20:21], axis=-1)
        assert fingers.max() < 0.25


def test_hand_poses_differ_and_open_is_rest():
    rest = handmodel.finger_local(handmodel.pose_vector("open") * 0)
    for k, v in anchor.finger_rest_local().items():
        assert np.allclose(rest[k], v)
    fist = handmodel.finger_local(handmodel.pose_vector("fist"))
    assert fist["index3"][2] > 0.02  # curled toward the palm (+n)


def test_normalisation_invariance():
    m = bvh.load(os.path.join(DATA, "cmu_mocap/m21_reduced_60fps/walk.bvh"))
    P = mapping.to_anchor(m, 1, fixed_pose="relaxed").positions
    Q, track, start = normalise.normalise(P)
    R = yaw_rotation(np.array(1.234))
    P2 = P @ R.T + np.array([3.0, 0.0, -2.0])
    Q2, track2, start2 = normalise.normalise(P2)
    assert np.allclose(Q, Q2, atol=1e-9) and np.allclose(track, track2, atol=1e-9)
    assert np.allclose(Q[:, 0], 0) and np.allclose(Q[:, 1, 2] - Q[:, 2, 2], 0, atol=1e-9)  # hips on the X axis
    assert np.all(Q[:, 1, 0] > Q[:, 2, 0])
    assert np.allclose(normalise.denormalise(Q2, track2, start2), P2, atol=1e-9)


def test_mirroring_keeps_canonical_frame():
    m = bvh.load(os.path.join(DATA, "cmu_mocap/m21_reduced_60fps/kick.bvh"))
    Q, _, _ = normalise.normalise(mapping.to_anchor(m, 3).positions)
    M = dataset.mirror_pose(Q)
    Qm, _, _ = normalise.normalise(M)
    assert np.allclose(M, Qm, atol=1e-9)
    assert np.allclose(dataset.mirror_pose(M), Q)


def test_split_rule_deterministic():
    groups = {f"g{i}": {"convention": "a", "frames": 100 + i} for i in range(10)}
    s1, s2 = dataset.assign_splits(groups), dataset.assign_splits(dict(reversed(list(groups.items()))))
    assert s1 == s2 and list(s1.values()).count("test") == 1 and list(s1.values()).count("val") == 1
