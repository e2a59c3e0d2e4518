"""The convention rule (docs/CONVENTIONS.md) on synthetic clips, and parity of the
Python readers with the C++ ones: ``upe-inspect FILE [AMC]`` against
``python3 -m upe_train.inspect FILE [AMC]`` on every BVH file and ASF/AMC pair of
tests/data and ../shared/data.

The C++ binary: $UPE_INSPECT, else build-ci/gcc-native/examples/upe-inspect, else
build/examples/upe-inspect. Without it the parity tests skip, except under CI
(env CI set), where they fail: a check CI cannot run must not pass silently.
"""

import glob
import json
import os
import subprocess

import numpy as np
import pytest

from upe_train import bvh, conventions, inspect
from upe_train.conventions import ConventionError

from cpp_tools import find_tool

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TEST_DATA = os.path.join(REPO, "tests", "data")
SHARED = os.path.join(REPO, "..", "shared", "data")
WORLD_TOL = 1e-5  # metres
SCALE_RTOL = 1e-9
# A normalised scale is 1.7 / height, and the C++ reader samples its Motion, whose
# rotations are stored as floats: the height (and so the scale) agrees to ~1e-7.
NORMALISED_RTOL = 1e-6


# --------------------------------------------------------------------------
# The rule on synthetic clips (no binary needed)

# A standing human in a Y-up, facing +Z, left = +X frame, in cm: (name, parent, position).
HUMAN = [
    ("Hips", -1, (0, 95, 0)),
    ("Spine", 0, (0, 110, 0)), ("Chest", 1, (0, 130, 0)), ("Neck", 2, (0, 150, 0)), ("Head", 3, (0, 160, 2)),
    ("Head_end", 4, (0, 175, 2)),
    ("LeftArm", 2, (18, 145, 0)), ("LeftForeArm", 6, (20, 118, 0)), ("LeftHand", 7, (21, 92, 3)),
    ("RightArm", 2, (-18, 145, 0)), ("RightForeArm", 9, (-20, 118, 0)), ("RightHand", 10, (-21, 92, 3)),
    ("LeftUpLeg", 0, (9, 92, 0)), ("LeftLeg", 12, (9, 50, 1)), ("LeftFoot", 13, (9, 8, -2)),
    ("LeftToe_end", 14, (9, 0, 14)),
    ("RightUpLeg", 0, (-9, 92, 0)), ("RightLeg", 16, (-9, 50, 1)), ("RightFoot", 17, (-9, 8, -2)),
    ("RightToe_end", 18, (-9, 0, 14)),
]
NAMES = [h[0] for h in HUMAN]
PARENTS = [h[1] for h in HUMAN]
POSE = np.array([h[2] for h in HUMAN], np.float64)
Y_TO_Z_UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float64)  # (x, y, z) -> (x, -z, y): +Y goes to +Z


def _clip(n=40, seed=0):
    """n frames of the standing human (Y up), walking along +Z with a small sway."""
    rng = np.random.default_rng(seed)
    frames = POSE[None] + rng.normal(0, 0.5, (n, len(POSE), 3))
    frames[:, :, 2] += np.linspace(0, 200, n)[:, None]
    return frames


def test_standing_human_in_a_z_up_world():
    clip = _clip() @ Y_TO_Z_UP.T
    r = conventions.resolve(NAMES, PARENTS, clip)
    assert (r.source_up, r.source_forward, r.facing, r.unit_name) == ("+Z", "-Y", "-Y", "centimetres")
    assert r.scale == 0.01 and r.pelvis == 0 and r.up_votes["+Z"] == 40
    # the minimal rotation undoes the Y -> Z turn exactly: the world is the original
    assert np.allclose(r.scale * clip @ r.m.T, 0.01 * _clip(), atol=1e-12)


def test_minimal_rotations():
    expect = {"+Y": ((1, 2, 3), "+Z"), "-Y": ((-1, -2, 3), "+Z"), "+Z": ((1, 3, -2), "-Y"),
              "-Z": ((1, -3, 2), "+Y"), "+X": ((-2, 1, 3), "+Z"), "-X": ((2, -1, 3), "+Z")}
    for up, (v, fwd) in expect.items():
        m = conventions.frame_change(up, conventions.DEFAULT_FORWARD[up])
        assert np.allclose(m @ np.array([1.0, 2, 3]), v), up
        assert conventions.DEFAULT_FORWARD[up] == fwd and np.isclose(np.linalg.det(m), 1.0)
        assert np.allclose(m @ conventions.axis_vector(up), (0, 1, 0))
    r = conventions.resolve(NAMES, PARENTS, _clip() @ Y_TO_Z_UP.T, forward="+X")  # a given forward is applied
    assert r.source_forward == "+X" and np.allclose(r.m @ (1, 0, 0), (0, 0, 1))
    with pytest.raises(ConventionError, match="not perpendicular"):
        conventions.resolve(NAMES, PARENTS, _clip() @ Y_TO_Z_UP.T, forward="-Z")


def _bvh_text(root_channels, root_values, crlf=False):
    """The standing human as a BVH (Y-up rest, cm), every frame with the given root
    channel values and zero joint rotations; mixed-case keywords and comments."""
    out = ["HIERARCHY", "# a comment line", "ROOT Hips"]
    children = {j: [k for k, p in enumerate(PARENTS) if p == j] for j in range(len(PARENTS))}

    def emit(j, ind):
        p = PARENTS[j]
        off = POSE[j] - (POSE[p] if p >= 0 else 0)
        out.append(ind + "{")
        out.append(ind + "  offset %g %g %g" % tuple(off))
        if p < 0:
            out.append(ind + "  CHANNELS %d %s" % (len(root_channels), " ".join(root_channels)))
        elif children[j]:
            out.append(ind + "  channels 3 Zrotation xrotation Yrotation")
        for c in children[j]:
            if children[c]:
                out.append(ind + "  JOINT " + NAMES[c])
                emit(c, ind + "  ")
            else:  # a leaf: End Site, named <parent>_end by the reader
                out.append(ind + "  End Site")
                o = POSE[c] - POSE[j]
                out.append(ind + "  {")
                out.append(ind + "    OFFSET %g %g %g" % tuple(o))
                out.append(ind + "  }")
        out.append(ind + "}")

    emit(0, "")
    nj = sum(1 for j in range(len(PARENTS)) if PARENTS[j] >= 0 and children[j])
    out += ["MOTION", "// another comment", f"Frames: {len(root_values)}", "Frame Time: 0.0333333"]
    for v in root_values:
        out.append(" ".join("%g" % x for x in list(v) + [0.0] * (3 * nj)))
    return ("\r\n" if crlf else "\n").join(out) + "\n"


def test_root_only_z_up_world():
    """A Y-up rest skeleton whose root turns it Z-up in every frame (Xrotation 90):
    the rule reads the animation, so up is +Z."""
    vals = [(0, 0, 95 + 0.1 * f, 90.0) for f in range(30)]
    raw = bvh.parse(_bvh_text(["Xposition", "Yposition", "Zposition", "Xrotation"], vals, crlf=True))
    assert [n for n in raw.skeleton.names if n.endswith("_end")] == ["Head_end", "LeftForeArm_end",
                                                                      "RightForeArm_end", "LeftFoot_end",
                                                                      "RightFoot_end"]
    m = bvh.to_motion(raw)
    r = m.resolved
    assert (r.source_up, r.source_forward, r.facing, r.unit_name) == ("+Z", "-Y", "-Y", "centimetres")
    p, _ = bvh.fk(m)
    head, foot = m.skeleton.index("Head"), m.skeleton.index("LeftFoot")
    assert np.all(p[:, head, 1] > p[:, foot, 1] + 1.0)  # upright in the output


def _random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def test_joint_frames_turned_at_random():
    """Baking random joint orients into the rest frames (as exporters do) changes the
    rest skeleton and every channel, not the animation: the same result."""
    rng = np.random.default_rng(3)
    clip = _clip(20) @ Y_TO_Z_UP.T
    S, J = clip.shape[:2]
    # local transforms of the clip with identity rotations: translations = world differences
    trans = clip.copy()
    for j, p in enumerate(PARENTS):
        if p >= 0:
            trans[:, j] = clip[:, j] - clip[:, p]
    rot = np.broadcast_to(np.eye(3), (S, J, 3, 3)).copy()
    Q = _random_rotations(rng, J)  # joint j's frame turned by Q[j]
    rot2, trans2 = rot.copy(), trans.copy()
    for j, p in enumerate(PARENTS):
        qp = Q[p] if p >= 0 else np.eye(3)
        rot2[:, j] = qp.T @ rot[:, j] @ Q[j]
        trans2[:, j] = trans[:, j] @ qp  # qp^T t
    w1 = conventions.fk_world(PARENTS, rot, trans)
    w2 = conventions.fk_world(PARENTS, rot2, trans2)
    assert np.allclose(w1, w2, atol=1e-9)
    assert not np.allclose(trans[0], trans2[0])  # the rest skeleton did change
    a, b = conventions.resolve(NAMES, PARENTS, w1), conventions.resolve(NAMES, PARENTS, w2)
    assert (a.source_up, a.source_forward, a.facing, a.unit_name) == (b.source_up, b.source_forward, b.facing,
                                                                      b.unit_name) == ("+Z", "-Y", "-Y", "centimetres")
    assert np.allclose(a.scale, b.scale) and np.allclose(a.source_height, b.source_height)


def test_errors_name_what_could_not_be_inferred():
    with pytest.raises(ConventionError, match="no pelvis"):
        conventions.resolve(["Hips"], [-1], np.zeros((5, 1, 3)))
    with pytest.raises(ConventionError, match="no pelvis"):  # a single chain
        conventions.resolve(["a", "b", "c"], [-1, 0, 1], np.arange(9.0).reshape(1, 3, 3))
    with pytest.raises(ConventionError, match="one point"):
        conventions.resolve(NAMES, PARENTS, np.ones((4, len(NAMES), 3)))
    lying = _clip(64)
    lying[32:] = lying[32:] @ Y_TO_Z_UP.T  # lying down half the time
    with pytest.raises(ConventionError, match=r"up axis ambiguous: \+Y in 50% and \+Z in 50% of 64 sampled frames"):
        conventions.resolve(NAMES, PARENTS, lying)
    bad = _clip(5)
    bad[3, 2, 1] = np.nan
    with pytest.raises(ConventionError, match="frame 3"):
        conventions.resolve(NAMES, PARENTS, bad)
    flat = _clip(5)
    flat[..., 1] = 0.0  # no height along the given up
    with pytest.raises(ConventionError, match="unit cannot be inferred"):
        conventions.resolve(NAMES, PARENTS, flat, up="+Y")
    r = conventions.resolve(NAMES, PARENTS, flat, up="+Y", explicit_scale=0.01)  # the scale given: fine
    assert r.unit_name == "explicit"


def test_never_upright_is_a_turned_world():
    """Crawling throughout looks like standing in a turned world: the rule reads
    the turned world's up (docs/CONVENTIONS.md), a given up is used as is."""
    clip = _clip(30) @ Y_TO_Z_UP.T
    assert conventions.resolve(NAMES, PARENTS, clip).source_up == "+Z"
    r = conventions.resolve(NAMES, PARENTS, clip, up="+Y")
    assert r.source_up == "+Y" and r.up_votes == {} and np.allclose(r.m, np.eye(3))


def test_sampling_and_median():
    assert conventions.sample_frames(0) == [] and conventions.sample_frames(1) == [0]
    assert conventions.sample_frames(64) == list(range(64))
    assert conventions.sample_frames(65) == list(range(0, 65, 2)) and len(conventions.sample_frames(3000)) <= 64
    assert conventions.lower_median([3, 1, 2, 4]) == 2 and conventions.lower_median([5]) == 5


def test_channel_subsets_and_local_translations():
    """Any subset and order of channels on any joint; position channels on a
    non-root joint replace those components of its OFFSET."""
    text = "\n".join([
        "hierarchy", "root Root", "{", "OFFSET 0 0 0", "CHANNELS 2 Yposition Zrotation",
        "JOINT A", "{", "OFFSET 1 0 0", "CHANNELS 4 Xrotation Xposition Zposition Yrotation",
        "End Site", "{", "OFFSET 0 1 0", "}", "}",
        "JOINT B {", "OFFSET -1 0 0", "CHANNELS 0", "END SITE", "{", "OFFSET 0 2 0", "}", "}", "}",
        "MOTION", "Frames: 2", "Frame Time: 0.1", "5 90 0 3 4 0", "6 0 90 2 0 0", ""])
    raw = bvh.parse(text)
    assert raw.skeleton.names == ["Root", "A", "A_end", "B", "B_end"] and raw.has_local_translations
    res = bvh.resolve(raw, up="+Y", scale=1.0)
    m = bvh.convert(raw, res)
    assert m.local_translations is not None and m.local_translations.shape == (2, 5, 3)
    p, _ = bvh.fk(m)
    # frame 0: root at y 5 turned 90 about Z; A's translation (3, 0, 4) -> (0, 3, 4) + root
    assert np.allclose(p[0, 0], (0, 5, 0)) and np.allclose(p[0, 1], (0, 8, 4))
    # frame 1: A turned 90 about X then its Y (0): A_end = A + Rz(0)Rx(90) (0, 1, 0) = A + (0, 0, 1)
    assert np.allclose(p[1, 1], (2, 6, 0)) and np.allclose(p[1, 2], (2, 6, 1))
    assert np.allclose(p[1, 4], (-1, 8, 0))
    r = bvh.resample(bvh.Motion(m.skeleton, m.rotations, m.root, 10.0, local_translations=m.local_translations),
                     20.0)
    assert r.local_translations.shape[0] == 3 and np.allclose(r.local_translations[1, 1], (2.5, 0, 2))


@pytest.mark.parametrize("text,what", [
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1\n", "ends after"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2\n", "values"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1\n2\n",
     "more frame lines"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 2 Xrotation Xrotation\n}\nMOTION\n", "twice"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 7 Xrotation\n}\nMOTION\n", "0..6"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nEnd Site\n{\nOFFSET 0 1 0\nCHANNELS 1 Xrotation\n}\n}\nMOTION\n",
     "End Site cannot"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nJOINT a\n{\nOFFSET 0 1 0\n}\n}\nMOTION\n", "used twice"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\nnan\n", "bad number"),
])
def test_bvh_reader_refuses(text, what):
    with pytest.raises(bvh.BvhError, match=what):
        bvh.parse(text)


# --------------------------------------------------------------------------
# Parity with the C++ reader

def _inspect_binary():
    return find_tool("upe-inspect", "UPE_INSPECT")


def _asf_for(amc):
    d, n = os.path.split(amc)
    subj = n.split("_")[0]
    c = [p for p in sorted(glob.glob(os.path.join(d, "*.asf")))
         if os.path.basename(p) in (subj + ".asf",) or os.path.basename(p).startswith(subj + "-")]
    return c[0] if c else None


def _inputs(root):
    """[(file,) or (asf, amc)] under root."""
    out = [(p,) for p in sorted(glob.glob(os.path.join(root, "**", "*.bvh"), recursive=True))]
    for amc in sorted(glob.glob(os.path.join(root, "**", "*.amc"), recursive=True)):
        a = _asf_for(amc)
        if a is not None:
            out.append((a, amc))
    return out


def _cpp(binary, args):
    r = subprocess.run([binary, *args], capture_output=True, text=True, timeout=120)
    try:
        out = json.loads(r.stdout)
    except ValueError:
        raise AssertionError(f"upe-inspect {' '.join(args)}: exit {r.returncode}, no JSON on stdout "
                             f"({r.stdout[:200]!r} / {r.stderr[:200]!r})")
    if (r.returncode != 0) != ("error" in out):
        raise AssertionError(f"upe-inspect {' '.join(args)}: exit {r.returncode} with {str(out)[:200]}")
    return out


def _differences(c, p):
    """What differs between the C++ and Python reports of one file ([] = none)."""
    if "error" in c or "error" in p:
        if "error" in c and "error" in p:
            return []
        return [f"C++: {c.get('error', 'no error')} | Python: {p.get('error', 'no error')}"]
    diff = []
    for k in ("up", "forward", "facing", "unit", "frames", "pelvis", "joints", "samples"):
        if c.get(k) != p.get(k):
            diff.append(f"{k}: C++ {str(c.get(k))[:120]} | Python {str(p.get(k))[:120]}")
    tol = NORMALISED_RTOL if p["unit"] == "normalised" else SCALE_RTOL
    if not np.isclose(c.get("scale", np.nan), p["scale"], rtol=tol, atol=0):
        diff.append(f"scale: C++ {c.get('scale')} | Python {p['scale']}")
    if not np.isclose(c.get("height", np.nan), p["height"], rtol=1e-6, atol=1e-9):
        diff.append(f"height: C++ {c.get('height')} | Python {p['height']}")
    wc, wp = np.asarray(c.get("world", []), np.float64), np.asarray(p["world"], np.float64)
    if wc.shape != wp.shape:
        diff.append(f"world: C++ shape {wc.shape} | Python {wp.shape}")
    elif wp.size:
        err = np.abs(wc - wp).max()
        if not err <= WORLD_TOL:
            s, j = np.unravel_index(np.argmax(np.abs(wc - wp).max(-1)), wp.shape[:2])
            diff.append(f"world: {err:.3g} m apart (sample {s}, joint {p['joints'][j]})")
    return diff


@pytest.mark.parametrize("root", ["tests/data", "shared/data"])
def test_reader_parity(root):
    binary = _inspect_binary()
    if binary is None:
        if os.environ.get("CI"):
            pytest.fail("upe-inspect not found ($UPE_INSPECT, build-ci/gcc-native/examples/upe-inspect, "
                        "build/examples/upe-inspect): the reader parity cannot be checked")
        pytest.skip("upe-inspect not built")
    base = TEST_DATA if root == "tests/data" else SHARED
    if not os.path.isdir(base):
        if os.environ.get("CI"):
            pytest.fail(f"{base} is missing")
        pytest.skip(f"{base} is missing")
    inputs = _inputs(base)
    assert inputs, f"no motion files under {base}"
    failures = []
    for args in inputs:
        p = inspect.inspect(*args)
        c = _cpp(binary, list(args))
        d = _differences(c, p)
        if d:
            failures.append(os.path.relpath(args[-1], base) + ": " + "; ".join(d))
    assert not failures, f"{len(failures)} of {len(inputs)} files differ:\n" + "\n".join(failures[:40])
