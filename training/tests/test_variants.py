"""BVH skeleton variants (upe_train.variants): every variant, written as text and re-parsed by
upe_train.bvh.parse, moves every mapped joint to s * R * (the truth's world position), every frame, to 1e-6
of the body size; plus the Euler conversion at gimbal lock, the renamed schemes, the rest-pose changes and
the suite's files and manifest."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from upe_train import bvh, variants as V
from upe_train.rotations import axis_rotation, euler_to_matrix

FIX = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "data", "bvh")
BASES = ["m21_walk", "daz_acrnn_salsa_01", "mb2010_01_01", "max_131_01", "fair1_dab"]
TOL = 1e-6


def _read(name):
    path = os.path.join(FIX, name + ".bvh")
    with open(path) as fh:
        raw = bvh.parse(fh.read())
    return path, raw


@pytest.fixture(scope="module")
def bases():
    out = {}
    for b in BASES:
        path, raw = _read(b)
        ctx = V.context_for(raw, path)
        out[b] = (raw, ctx, V.rig_from_raw(raw))
    return out


def _world(text):
    raw = bvh.parse(text)
    return raw, V.fk_raw(raw)[0]


def _size(raw):
    return np.ptp(V.rest_positions(raw.skeleton.parents, raw.skeleton.offsets), axis=0).max()


def test_bases_are_recognised(bases):
    assert {b: bases[b][1].convention for b in BASES} == {
        "m21_walk": "m21", "daz_acrnn_salsa_01": "daz", "mb2010_01_01": "cmu_mb", "max_131_01": "cmu_max",
        "fair1_dab": "fair"}
    assert bases["m21_walk"][1].unit_m == 0.01 and abs(bases["mb2010_01_01"][1].unit_m - 0.0254 / 0.45) < 1e-15
    assert bases["fair1_dab"][1].unit_m is None


def test_original_is_rewritten_exactly(bases):
    for b in BASES:
        raw = bases[b][0]
        back = bvh.parse(V.raw_text(raw))
        assert back.skeleton.names == raw.skeleton.names and back.channels == raw.channels
        assert np.array_equal(back.data, raw.data) and np.array_equal(back.skeleton.offsets, raw.skeleton.offsets)
        assert back.frame_time == raw.frame_time
        # the raw local transforms of this module agree with upe_train.bvh's reading of the same file
        ref = getattr(bvh, "_local_transforms", None)  # private there: checked only while it exists
        if ref is not None:
            rot, trans = V.raw_local(raw)
            ref_rot, ref_trans = ref(raw)
            assert np.allclose(rot, ref_rot, atol=1e-14) and np.allclose(trans, ref_trans, atol=1e-12)


@pytest.mark.parametrize("variant", list(V.VARIANTS))
@pytest.mark.parametrize("base", BASES)
def test_variant_keeps_world_motion(bases, base, variant):
    raw, ctx, rig = bases[base]
    try:
        v = V.make_variant(rig, ctx, variant, seed=3, base=base)
    except V.NotApplicable:
        assert (variant == "no_fingers" and base == "m21_walk") or (
            variant in V.UNIT_VARIANTS and ctx.unit_m is None), f"{variant} should apply to {base}"
        return
    truth_rig = v.truth if v.truth is not None else rig
    truth_text = V.raw_text(raw) if v.truth is None else V.rig_text(v.truth)
    text = V.rig_text(v.rig)
    var_raw, xv = _world(text)
    tru_raw, xt = _world(truth_text)
    assert var_raw.data.shape[0] == tru_raw.data.shape[0] == raw.data.shape[0]
    joints = V.joint_map(v, truth_rig)
    assert set(joints) == set(var_raw.skeleton.names)  # every written joint (End Sites too) is in the map
    mapped = {k: t for k, t in joints.items() if t is not None}
    assert len(set(mapped.values())) == len(mapped)  # one-to-one
    assert set(mapped.values()) <= set(tru_raw.skeleton.names)
    iv = {n: i for i, n in enumerate(var_raw.skeleton.names)}
    it = {n: i for i, n in enumerate(tru_raw.skeleton.names)}
    a = xv[:, [iv[k] for k in mapped]]
    b = v.scale * xt[:, [it[t] for t in mapped.values()]] @ np.asarray(v.rotation).T
    err = np.abs(a - b).max() / (v.scale * _size(tru_raw))
    assert err < TOL, f"{base}/{variant}: {err:.3g}"
    # what is not mapped is what the variant is about
    lost = set(tru_raw.skeleton.names) - set(mapped.values())
    extra = [k for k, t in joints.items() if t is None]
    if variant == "fewer_spine":
        assert len(lost) == 1 and not extra
        k = next(iter(lost))
        assert ctx.roles[k].startswith("spine")
        assert np.allclose(bvh.parse(truth_text).data.shape, raw.data.shape)
        assert not np.allclose(xt, V.fk_raw(raw)[0])  # the stiffened truth really differs from the original
    elif variant == "no_fingers":
        assert lost and all(ctx.roles.get(n[:-4] if n.endswith("_end") else n, "").startswith(V.FINGER_ROLES)
                            for n in lost)
        assert all(k.endswith("_end") for k in extra)  # the new End Sites of the hands
    elif variant == "split":
        assert not lost and len(extra) == 8 and all(k.endswith("_mid") for k in extra)
        for k in extra:  # the inserted joints sit at the bone midpoints
            j = iv[k]
            c = var_raw.skeleton.parents.index(j)
            p = var_raw.skeleton.parents[j]
            assert np.abs(xv[:, j] - (xv[:, p] + xv[:, c]) / 2).max() < TOL * _size(var_raw)
    elif variant == "helpers":
        assert not lost and len(extra) == 14
    else:
        assert not lost and not extra


@pytest.mark.parametrize("base", BASES)
def test_world_and_scale(bases, base):
    raw, ctx, rig = bases[base]
    assert np.allclose(V.make_variant(rig, ctx, "zup_file").rotation, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    zf = bvh.parse(V.rig_text(V.make_variant(rig, ctx, "zup_file").rig))
    x0 = V.rest_positions(raw.skeleton.parents, raw.skeleton.offsets)
    x1 = V.rest_positions(zf.skeleton.parents, zf.skeleton.offsets)
    assert np.allclose(x1, x0 @ V.M_ZUP.T)  # the rest pose is turned too (the file is Z-up)
    zr = bvh.parse(V.rig_text(V.make_variant(rig, ctx, "zup_root").rig))
    assert np.allclose(zr.skeleton.offsets[1:], raw.skeleton.offsets[1:])  # only the root carries M
    if ctx.unit_m is not None:
        mm = V.make_variant(rig, ctx, "millimetres")
        inch = V.make_variant(rig, ctx, "inches")
        assert np.isclose(mm.scale, ctx.unit_m / 0.001) and np.isclose(inch.scale, ctx.unit_m / 0.0254)
    six = bvh.parse(V.rig_text(V.make_variant(rig, ctx, "six_channels").rig))
    assert all(len(c) == 6 and c[:3] == ["Xposition", "Yposition", "Zposition"]
               for c, e in zip(six.channels, six.skeleton.is_end_site) if not e)


def _bone_dirs(raw):
    x = V.rest_positions(raw.skeleton.parents, raw.skeleton.offsets)
    out = {}
    for j, p in enumerate(raw.skeleton.parents):
        d = x[j] - x[p] if p >= 0 else np.zeros(3)
        if p >= 0 and np.linalg.norm(d) > 1e-6 * _size(raw):
            out[raw.skeleton.names[j]] = d / np.linalg.norm(d)
    return out


@pytest.mark.parametrize("base", BASES)
def test_rest_pose_changes(bases, base):
    raw, ctx, rig = bases[base]
    d0 = _bone_dirs(raw)
    turned = bvh.parse(V.rig_text(V.make_variant(rig, ctx, "turned", seed=1).rig))
    d1 = _bone_dirs(turned)
    ang = [np.degrees(np.arccos(np.clip(d0[n] @ d1[n], -1, 1))) for n in d0]
    assert max(ang) > 30.0 and np.median(ang) > 30.0
    # bones_x: every joint's first child with a nonzero offset lies along +X
    bx = bvh.parse(V.rig_text(V.make_variant(rig, ctx, "bones_x").rig))
    for j in range(len(bx.skeleton.names)):
        kids = [c for c, p in enumerate(bx.skeleton.parents) if p == j and np.linalg.norm(bx.skeleton.offsets[c]) > 1e-9]
        if kids:
            o = bx.skeleton.offsets[kids[0]]
            assert o[0] > 0 and np.abs(o[1:]).max() < 1e-7 * np.linalg.norm(o)
    # apose: the rest upper arms point 45 deg below the horizontal; the other bones keep their directions
    ap = bvh.parse(V.rig_text(V.make_variant(rig, ctx, "apose").rig))
    x = V.rest_positions(ap.skeleton.parents, ap.skeleton.offsets)
    up = V._up_vector(rig, ctx)
    for s in "lr":
        ua = [n for n, r in ctx.roles.items() if r == f"upperarm_{s}"][0]
        fa = [n for n, r in ctx.roles.items() if r == f"forearm_{s}"][0]
        d = x[ap.skeleton.names.index(fa)] - x[ap.skeleton.names.index(ua)]
        assert abs(np.degrees(np.arcsin(d @ up / np.linalg.norm(d))) + 45.0) < 1e-6
    d2 = _bone_dirs(ap)
    legs = [n for n, r in ctx.roles.items() if r.startswith(("thigh", "shin", "foot", "spine"))]
    assert all(np.allclose(d0[n], d2[n]) for n in legs if n in d0)


EXPECTED_NAMES = {
    "mixamo": ["mixamorig:Hips", "mixamorig:LeftUpLeg", "mixamorig:LeftLeg", "mixamorig:LeftFoot",
               "mixamorig:LeftToeBase", "mixamorig:RightUpLeg", "mixamorig:Spine", "mixamorig:Spine1",
               "mixamorig:Neck", "mixamorig:Head", "mixamorig:LeftShoulder", "mixamorig:LeftArm",
               "mixamorig:LeftForeArm", "mixamorig:LeftHand", "mixamorig:RightHand"],
    "unreal": ["pelvis", "thigh_l", "calf_l", "foot_l", "ball_l", "thigh_r", "spine_01", "spine_02", "neck_01",
               "head", "clavicle_l", "upperarm_l", "lowerarm_l", "hand_l", "hand_r"],
    "blender": ["hips", "thigh.L", "shin.L", "foot.L", "toe.L", "thigh.R", "spine", "spine.001", "neck", "head",
                "shoulder.L", "upper_arm.L", "forearm.L", "hand.L", "hand.R"],
    "daz_names": ["hip", "lThighBend", "lShin", "lFoot", "lToe", "rThighBend", "abdomenLower", "chestUpper",
                  "neckLower", "head", "lCollar", "lShldrBend", "lForearmBend", "lHand", "rHand"],
}
M21_ORDER = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "Spine", "Spine1", "Neck1",
             "Head", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "RightHand"]


@pytest.mark.parametrize("scheme", list(V.SCHEMES))
def test_renamed_roles(bases, scheme):
    raw, ctx, rig = bases["m21_walk"]
    v = V.make_variant(rig, ctx, scheme)
    parsed = bvh.parse(V.rig_text(v.rig))
    joints = V.joint_map(v, rig)
    assert parsed.skeleton.parents == raw.skeleton.parents and parsed.channels == raw.channels
    assert np.array_equal(parsed.skeleton.offsets, raw.skeleton.offsets)
    for new, orig in zip(EXPECTED_NAMES[scheme], M21_ORDER):
        assert joints[new] == orig
    # the daz base: the required roles are all named, fingers too, and the extra joints are neutral
    raw, ctx, rig = bases["daz_acrnn_salsa_01"]
    v = V.make_variant(rig, ctx, scheme)
    names = set(v.rig.names)
    spine = [ctx.roles[rig.names[j]] for j in ctx.spine(rig)]
    required = ["hips", "spine1", "spine2", "neck", "head"] + [f"{r}_{s}" for s in "lr" for r in (
        "clavicle", "upperarm", "forearm", "hand", "thigh", "shin", "foot", "index1", "thumb1")]
    for role in required:
        n = V.SCHEMES[scheme](role, spine)
        assert n is not None and n in names, (scheme, role)
    neutral = {n for n, e in zip(v.rig.names, v.rig.is_end) if n.startswith("joint_") and not e}
    eyes = {"joint_5", "joint_7"} if scheme == "unreal" else set()  # the Unreal scheme has no eye bones
    assert neutral == {"joint_47", "joint_52"} | eyes  # the Buttock joints (no role in any scheme)
    assert len(set(v.rig.names)) == len(v.rig.names)


ORDER_CASES = [(o, s) for o in V.ORDERS for s in (1.0, -1.0)]


@pytest.mark.parametrize("order,sign", ORDER_CASES)
def test_euler_exact_near_gimbal_lock(order, sign):
    rng = np.random.default_rng(5)
    R = []
    for delta in (0.0, 1e-15, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3):
        for _ in range(20):
            a, c = rng.uniform(-np.pi, np.pi, 2)
            m = axis_rotation(order[0], a) @ axis_rotation(order[1], sign * (np.pi / 2 - delta)) @ axis_rotation(order[2], c)
            R.append(m)
    R += [V.random_rotation(rng) for _ in range(200)]
    R += [np.eye(3), axis_rotation("X", np.pi), axis_rotation("Y", np.pi), axis_rotation("Z", np.pi)]
    R = np.stack(R)
    ang = V.matrix_to_euler(R, order)
    assert np.abs(euler_to_matrix(ang, order) - R).max() < 1e-13
    assert np.all(np.abs(ang) <= 180.0 + 1e-9) and np.all(np.abs(ang[:, 1]) <= 90.0 + 1e-9)
    # ... and through the text: a two-joint file whose child rotation is at/near gimbal lock
    F = R.shape[0]
    rig = V.Rig(["a", "b", "b_end"], [-1, 0, 1], np.array([[0, 0, 0], [0, 10.0, 0], [3.0, 7.0, 11.0]]),
                np.array([False, False, True]), np.broadcast_to(np.eye(3), (F, 3, 3, 3)).copy(),
                np.broadcast_to(np.array([[0, 0, 0], [0, 10.0, 0], [3.0, 7.0, 11.0]]), (F, 3, 3)).copy(),
                [True, False, False], ["ZXY", order, ""], 1 / 30, [0, 1, 2])
    rig.rot[:, 0] = R[::-1]
    rig.rot[:, 1] = R
    back = bvh.parse(V.rig_text(rig))
    assert back.channels[1] == [f"{x}rotation" for x in order]
    x0 = V.fk_rig(rig)[0]
    x1 = V.fk_raw(back)[0]
    # %.9g of angles near 180 deg resolves ~1e-8 rad: the error stays at print precision (a wrong conversion
    # near gimbal lock is off by up to the bone length)
    assert np.abs(x0 - x1).max() < 1e-7 * 24.0


def test_naive_euler_would_fail():
    """The residual step matters: solving the third angle from the (tiny) gimbal elements directly, as a
    naive conversion does, misses the matrix by far more than the writer's 1e-9 self-check."""
    a, c, delta = 0.7, -1.1, 1e-9
    R = axis_rotation("Z", a) @ axis_rotation("X", np.pi / 2 - delta) @ axis_rotation("Y", c)
    assert V.euler_error(R, "ZXY") < 1e-14
    # naive ZXY: x = asin(R21), z = atan2(-R01, R11), y = atan2(-R20, R22)
    x = np.arcsin(np.clip(R[2, 1], -1, 1))
    z = np.arctan2(-R[0, 1], R[1, 1])
    y = np.arctan2(-R[2, 0], R[2, 2])
    naive = euler_to_matrix(np.rad2deg([z, x, y]), "ZXY")
    assert np.abs(naive - R).max() > 1e-9


def test_formatting_never_uses_exponents():
    s = V._fmt_values([1.5e-7, -2e-12, 123456789012.0, 0.0, -0.0, 1e-20, 12.25], exact=False)
    assert all("e" not in x for x in s)
    assert [float(x) for x in s] == pytest.approx([1.5e-7, -2e-12, 123456789012.0, 0, 0, 0, 12.25], abs=1e-15)
    e = V._fmt_values([1.5e-7, 0.1, 1e-5], exact=True)
    assert all("e" not in x for x in e) and [float(x) for x in e] == [1.5e-7, 0.1, 1e-5]


def test_suite_and_cli(tmp_path):
    paths = [os.path.join(FIX, b + ".bvh") for b in ("m21_walk", "daz_acrnn_salsa_01", "mb2010_01_01")]
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "make_variants.py")
    cmd = [sys.executable, script, "--out", str(tmp_path), "--frames", "7", "--seed", "2"]
    for p in paths:
        cmd += ["--bvh", p]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    by = {(e["base"], e["variant"]): e for e in manifest}
    assert len(by) == len(manifest) == 3 * len(V.VARIANTS) - 1  # m21 has no fingers
    for e in manifest:
        assert (tmp_path / e["file"]).is_file() and (tmp_path / e["truth"]).is_file()
        assert e["max_error_rel"] < TOL
        assert np.asarray(e["world"]["rotation"]).shape == (3, 3)
        t = bvh.parse((tmp_path / e["truth"]).read_text())
        assert t.data.shape[0] == 7
    assert by[("m21_walk", "fewer_spine")]["truth"] == "m21_walk/fewer_spine_truth.bvh"
    assert by[("m21_walk", "turned")]["truth"] == "m21_walk/original.bvh"
    assert by[("daz_acrnn_salsa_01", "zup_root")]["world"]["rotation"] == V.M_ZUP.tolist()
    assert np.isclose(by[("mb2010_01_01", "inches")]["world"]["scale"], 1 / 0.45)
    assert np.isclose(by[("m21_walk", "millimetres")]["world"]["scale"], 10.0)
    orig = bvh.parse((tmp_path / "m21_walk" / "original.bvh").read_text())
    src = bvh.parse(open(paths[0]).read())
    assert np.array_equal(orig.data, src.data[:7])
    # deterministic with the seed
    again = tmp_path / "again"
    r = subprocess.run(cmd[:3] + [str(again)] + cmd[4:], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0
    assert (again / "m21_walk" / "turned.bvh").read_text() == (tmp_path / "m21_walk" / "turned.bvh").read_text()


def test_output_folder_names():
    assert V.unique_stems(["d/indian/04.bvh", "d/martial/03.bvh", "d/max_friendly/131_01.bvh", "x/walk.bvh",
                           "y/walk.bvh", "m/female-walk.bvh"]) == [
        "indian_04", "martial_03", "max_friendly_131_01", "x_walk", "y_walk", "female-walk"]
