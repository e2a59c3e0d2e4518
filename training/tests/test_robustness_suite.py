"""The robustness suite as a test: held-out takes of three conventions, their
exact-ground-truth variants (training/make_variants.py: other rest poses, bone
axes, units, up axes, channels, joints added and removed, naming schemes), each
retargeted both ways by the product (``upe-retarget``) and scored against the
truth (training/robustness_suite.py). Targets (issue "any human, any file"):
every variant, both ways, <= 3 cm on a 1.70 m body and <= 2x the identity
retarget of the same take (the take onto its own skeleton, through the whole
pipeline). The committed table with full takes is in tests/README.md.

Needs the built ``upe-retarget`` ($UPE_RETARGET, else build-ci/gcc-native/ or
build/examples/) and the shipped models; without them the test skips, except
under CI (env CI set), where it fails.
"""

import math
import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
TRAINING = os.path.dirname(HERE)
REPO = os.path.dirname(TRAINING)
sys.path.insert(0, TRAINING)

import make_variants  # noqa: E402
import robustness_suite  # noqa: E402
from cpp_tools import find_tool  # noqa: E402

SHARED = os.path.join(REPO, "..", "shared", "data", "cmu_mocap")
# Held-out takes (training/split_manifest.json "test") of three conventions.
TAKES = [
    os.path.join(SHARED, "daz_friendly_acrnn", "indian", "04.bvh"),
    os.path.join(SHARED, "mb_friendly_2010", "walk_trial_unidentified.bvh"),
    os.path.join(SHARED, "m21_reduced_60fps", "female-walk.bvh"),
]
FRAMES = 90


def _binary():
    return find_tool("upe-retarget", "UPE_RETARGET")


@pytest.fixture(scope="module")
def suite_result(tmp_path_factory):
    binary = _binary()
    models = os.path.join(REPO, "models")
    missing = [p for p in TAKES if not os.path.isfile(p)]
    if binary is None or missing or not os.path.isfile(os.path.join(models, "core.upew")):
        why = f"upe-retarget {binary}, models {models}, takes missing {missing}"
        if os.environ.get("CI"):
            pytest.fail("the robustness suite cannot run in CI: " + why)
        pytest.skip(why)
    out = str(tmp_path_factory.mktemp("suite"))
    args = sum((["--bvh", t] for t in TAKES), []) + ["--out", out, "--frames", str(FRAMES), "--seed", "0"]
    assert make_variants.main(args) == 0
    return robustness_suite.run(out, binary, models)


def test_every_variant_meets_the_targets(suite_result):
    rows = [r for r in suite_result["rows"] if r["variant"] != "identity"]
    assert len(rows) >= 40  # 16 variants x 3 takes, less m21's no_fingers
    failures = []
    for r in rows:
        limit = min(3.0, 2.0 * r["identity"])
        for way in ("to_original", "to_variant"):
            v = r[way]
            if not (math.isfinite(v) and v <= limit):
                failures.append(f"{r['base']} {r['variant']} {way}: {v:.2f} cm > {limit:.2f} "
                                f"({r.get(way + '_error') or r.get(way + '_paths')})")
    assert not failures, "\n".join(failures)


def test_the_identity_is_measured_through_the_pipeline(suite_result):
    # The yardstick is not a shortcut: a real retarget leaves a real, finite error.
    for base, v in suite_result["identity"].items():
        assert 0.05 < v < 3.0, (base, v)


def test_frame_and_file_variants_cost_nothing(suite_result):
    # Variants that change only joint frames, units, axes, channels or names must
    # give the identity's figure (the same module, converted exactly).
    exact = {"turned", "bones_x", "apose", "zup_root", "zup_file", "millimetres", "inches", "six_channels",
             "mixamo", "unreal", "blender", "daz_names"}
    for r in suite_result["rows"]:
        if r["variant"] in exact:
            for way in ("to_original", "to_variant"):
                assert abs(r[way] - r["identity"]) < 0.05, (r["base"], r["variant"], way, r[way], r["identity"])
