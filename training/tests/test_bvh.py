import os

import numpy as np

from conftest import DATA
from upe_train import anchor, bvh


def _load(rel, **kw):
    return bvh.load(os.path.join(DATA, rel), **kw)


def test_cmu_mb_units_tpose_and_facing():
    m = _load("cmu_mocap/mb_friendly_2010/walk_trial_unidentified.bvh", fps=None)
    assert m.resolved.unit_name == "cmu_units" and m.resolved.source_up == "+Y"
    assert m.dropped_frames == [0] and m.frame_count == 343
    rest, _ = bvh.fk(m, rest=True)
    sk = m.skeleton
    assert rest[0, sk.index("LeftUpLeg"), 0] > 0  # +X is the character's left
    assert rest[0, sk.index("LeftToeBase_end"), 2] > rest[0, sk.index("LeftFoot"), 2]  # toes point +Z
    h = rest[0, :, 1].max() - rest[0, :, 1].min()
    assert 1.3 < h < 1.6


def test_fair_z_up_is_converted():
    m = _load("fair_animated_drawings/fair1/dab.bvh", fps=None)
    assert m.resolved.source_up == "+Z" and m.resolved.unit_name == "normalised"
    p, _ = bvh.fk(m)
    sk = m.skeleton
    assert np.all(p[:, sk.index("Head"), 1] > p[:, sk.index("Hips"), 1])
    rest, _ = bvh.fk(m, rest=True)
    assert rest[0, sk.index("LeftUpLeg"), 0] > 0 and rest[0, sk.index("LeftToeBase_end"), 2] > 0
    # normalised: the lower median of the sampled frames' heights is 1.7 m
    samples = p[m.resolved.sample_frames]
    h = np.sort(samples[..., 1].max(1) - samples[..., 1].min(1))
    assert abs(h[(len(h) - 1) // 2] - 1.7) < 1e-9


def test_tpose_detection_daz():
    assert _load("cmu_mocap/daz_friendly_eunhoj/85_02.bvh", fps=None).dropped_frames == [0]
    assert _load("cmu_mocap/daz_friendly_acrnn/martial/04.bvh", fps=None).dropped_frames == [0]  # cgspeed Daz rest frame
    assert _load("cmu_mocap/daz_friendly_salsa_beemsoft/60_10_scaled.bvh", fps=None).dropped_frames == []
    assert _load("cmu_mocap/m21_reduced_60fps/kick.bvh", fps=None).dropped_frames == []


def test_resample_integer_ratio_is_exact():
    full = _load("cmu_mocap/mb_friendly_2010/walk_trial_unidentified.bvh", fps=None)
    r = bvh.resample(full, 30.0)
    assert r.frame_count == (full.frame_count - 1) // 4 + 1
    assert np.array_equal(r.rotations[3], full.rotations[12])
    m60 = _load("cmu_mocap/m21_reduced_60fps/walk.bvh", fps=30.0)
    assert m60.fps == 30.0 and m60.frame_count == 81


def test_resample_fractional_rate():
    m = _load("fair_animated_drawings/fair1/jumping.bvh", fps=30.0)  # 119.88 Hz
    assert m.frame_count == int(np.floor(653 / 119.88 * 30 + 1e-9)) + 1
    q = m.rotations
    assert np.allclose(q @ np.swapaxes(q, -1, -2), np.eye(3), atol=1e-9)


def test_conventions_identified():
    for rel, conv in [("cmu_mocap/mb_friendly_2010/01_01.bvh", "cmu_mb"), ("cmu_mocap/max_friendly/131_02.bvh", "cmu_max"),
                      ("cmu_mocap/daz_friendly_acrnn/standard.bvh", "daz"), ("cmu_mocap/m21_reduced_60fps/kick.bvh", "m21"),
                      ("fair_animated_drawings/fair1/zombie.bvh", "fair")]:
        with open(os.path.join(DATA, rel)) as fh:
            raw = bvh.parse(fh.read())
        sk = raw.skeleton
        assert anchor.identify(sk.names) == conv
        assert int((~sk.is_end_site).sum()) == anchor.SOURCE_JOINT_COUNTS[conv]
