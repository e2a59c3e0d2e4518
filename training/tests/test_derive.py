"""Derived skeletons (retarget ground truth): same world positions, by FK, to 1e-5 m."""
import os

import numpy as np
import pytest
import torch

from conftest import DATA
from upe_train import bvh, derive, retarget, topology

WALK = os.path.join(DATA, "cmu_mocap/m21_reduced_60fps/walk.bvh")
DAZ = os.path.join(DATA, "cmu_mocap/daz_friendly_eunhoj/85_02.bvh")


def _short(path):
    m = bvh.load(path)
    return bvh.Motion(m.skeleton, m.rotations[:90], m.root[:90], m.fps, m.source_path)


@pytest.fixture(scope="module")
def walk():
    return _short(WALK)


@pytest.fixture(scope="module")
def daz():
    return _short(DAZ)


@pytest.mark.parametrize("name", sorted(derive.DERIVED))
def test_derived_skeleton_keeps_world_positions(walk, daz, name):
    src = walk if derive.DERIVED[name].base == "m21" else daz
    base, d = derive.derive(src, name)
    Pb, Pd = bvh.fk(base)[0], bvh.fk(d)[0]
    bi, di = derive.shared_joints(base.skeleton, d.skeleton)
    assert np.abs(Pb[:, bi] - Pd[:, di]).max() < 1e-5
    assert len(bi) == d.skeleton.joint_count or derive.DERIVED[name].kind == "split"
    kind, first = derive.DERIVED[name].kind, derive.DERIVED[name].joints[0]
    if kind == "split":
        assert d.skeleton.joint_count == src.skeleton.joint_count + len(derive.DERIVED[name].joints)
        sk, k = src.skeleton, src.skeleton.index(first)
        mid = (Pb[:, sk.parents[k]] + Pb[:, k]) / 2
        assert np.abs(Pd[:, d.skeleton.index(first + "_mid")] - mid).max() < 1e-5
    if kind == "apose":  # arms 45 deg down at rest, local rotations changed
        rest = bvh.fk(d, rest=True)[0][0]
        sk = d.skeleton
        elbow = next(c for c, p in enumerate(sk.parents) if p == sk.index(first))
        down = lambda v: np.degrees(np.arcsin(-v[1] / np.linalg.norm(v)))  # noqa: E731
        r0 = bvh.fk(src, rest=True)[0][0]
        assert down(rest[elbow] - rest[sk.index(first)]) == pytest.approx(down(r0[elbow] - r0[sk.index(first)]) + 45,
                                                                       abs=0.5)
        assert np.abs(d.rotations - src.rotations).max() > 0.5
    if kind == "remove":  # the stiffened base is still close to the capture
        assert not set(derive.DERIVED[name].joints) & set(d.skeleton.names)
        assert np.abs(Pb - bvh.fk(src)[0]).max() < 0.05


def test_derived_topology_data_and_retarget_shapes():
    d = topology.load_dirs([os.path.dirname(WALK)], progress=False, derive="m21_apose", minutes=0.1)
    assert d.convention == "m21_apose" and d.names[d.lhip] == "LeftUpLeg"
    Q, A, R, O = d.arrays("train")
    pos = topology.fk_torch(torch.from_numpy(R[:32]), torch.from_numpy(O[:32]), d.parents)
    assert float((pos - torch.from_numpy(Q[:32])).abs().max()) < 1e-4
    test = [c for c in d.clips if c.split == "test"]
    assert test and np.abs(test[0].source_Q - test[0].Q).max() < 1e-5  # apose: every joint is shared
    from upe_train import models

    torch.manual_seed(0)
    core = models.Core(width=16)
    m = topology.TopologyModule(d.joints, d.parents, 16, 16)
    r = retarget.retarget_metric(m, m, d, core)
    assert r["frames"] == test[0].Q.shape[0] and r["joints"] == d.joints


def test_fg_pair_augmentation_is_exact_without_perturbation():
    """augment_pairs with the captured rotations / offsets gives back (Q, A): the anchor of
    an augmented pose follows from the same correspondence as the data's."""
    d = topology.load_dirs([os.path.dirname(WALK)], progress=False)  # ten subjects (offsets differ per file)
    Q, A, R, O = (torch.from_numpy(x) for x in d.arrays("train"))
    idx = torch.arange(0, Q.shape[0], 97)
    q, a, r, o = Q[idx], A[idx], R[idx], O[idx]
    (W, wi), hands = d.anchor_map()
    is_end = torch.tensor([n.endswith("_end") for n in d.names])
    q2, a2 = topology.augment_pairs(q, a, r, o, W[wi[idx]], hands, torch.Generator().manual_seed(0), d.parents,
                                    is_end, d.lhip, d.rhip, r2=r, o2=o)
    assert float((q2 - q).abs().max()) < 1e-4 and float((a2 - a).abs().max()) < 1e-4
