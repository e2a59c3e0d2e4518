"""pytest for upe_weights.py: round trips, determinism, every validation rule,
and that the committed fixtures in tests/data/weights are up to date."""

import os
import struct
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import make_fixtures as mf  # noqa: E402
import upe_weights as uw  # noqa: E402

FIXTURES = os.path.normpath(mf.DEFAULT_OUT)


def code_of(data: bytes) -> str:
    try:
        uw.decode(data)
    except uw.WeightsError as e:
        return e.code
    return "ok"


def edited(data: bytes, offset: int, fmt: str, *values) -> str:
    """Parse result after editing `data` and recomputing its checksum."""
    return code_of(mf.patch(data, offset, fmt, *values))


@pytest.fixture(scope="module")
def base() -> bytes:
    return mf.mlp_file("f32")


# ------------------------------------------------------------------ round trips


@pytest.mark.parametrize("dtype", ["f32", "f16", "bf16"])
def test_round_trip_each_dtype(tmp_path, dtype):
    tensors = mf.mlp_tensors()
    path = tmp_path / "w.upew"
    sk = mf.test_skeleton()
    uw.write(path, tensors, dtype=dtype, module_kind="topology", skeleton_name="biped", core_id=2**64 - 1,
             skeleton=sk, norms={"input_mean": [1, 2, 3]}, values={"mlp.activations": "relu relu linear", "k": ""})
    f = uw.read(path)
    assert f.version == (1, 0)
    assert (f.module_kind, f.skeleton_name, f.core_id) == ("topology", "biped", 2**64 - 1)
    assert list(f.tensors) == sorted(tensors)
    for name, t in tensors.items():
        want = dtype if name.endswith(".weight") else "f32"
        assert f.dtypes[name] == want
        assert f.tensors[name].dtype == np.float32 and f.tensors[name].shape == t.shape
        if want == "f32":
            expect = t
        elif want == "f16":
            expect = t.astype(np.float16).astype(np.float32)
        else:
            expect = uw.bf16_bits_to_f32(uw.f32_to_bf16_bits(t)).reshape(t.shape)
        np.testing.assert_array_equal(f.tensors[name], expect)
        assert f.offsets[name] % 64 == 0
    assert f.values == {"mlp.activations": "relu relu linear", "k": ""}
    np.testing.assert_array_equal(f.norms["input_mean"], [1, 2, 3])
    assert f.skeleton["names"] == sk["names"]
    np.testing.assert_array_equal(f.skeleton["parents"], sk["parents"])
    np.testing.assert_array_equal(f.skeleton["offsets"], np.asarray(sk["offsets"], np.float32))
    np.testing.assert_array_equal(f.skeleton["rotations"], np.asarray(sk["rotations"], np.float32))
    layers = uw.mlp_layers(f, "mlp")
    assert [(a, p) for _, _, a, p in layers] == [("relu", 0.0), ("relu", 0.0), ("linear", 0.0)]


def test_ranks_and_overrides():
    t = {"r1": np.arange(3.0), "r2": np.ones((2, 3)), "r3": np.ones((2, 1, 3)), "r4": np.ones((1, 2, 1, 3))}
    f = uw.decode(uw.encode(t, module_kind="core", dtypes={"r3": "bf16", "r4": "f16"}))
    assert {k: v.shape for k, v in f.tensors.items()} == {k: v.shape for k, v in t.items()}
    assert f.dtypes == {"r1": "f32", "r2": "f32", "r3": "bf16", "r4": "f16"}
    assert f.skeleton is None and f.norms == {} and f.values == {}


def test_no_tensors_is_valid():
    f = uw.decode(uw.encode({}, module_kind="preset", values={"a": "b"}))
    assert f.tensors == {} and f.values == {"a": "b"}


def test_deterministic_and_order_independent():
    t = mf.mlp_tensors()
    a = uw.encode(t, module_kind="core", values={"x": "1", "y": "2"}, norms={"m": [1.0], "s": [2.0]})
    b = uw.encode(dict(reversed(list(t.items()))), module_kind="core", values={"y": "2", "x": "1"},
                  norms={"s": [2.0], "m": [1.0]})
    assert a == b
    assert a == uw.encode(t, module_kind="core", values={"x": "1", "y": "2"}, norms={"m": [1.0], "s": [2.0]})


def test_layout_is_as_specified(base):
    assert base[:8] == b"UPEWGHTS"
    assert base[8:12] == bytes([0x4D, 0x3C, 0x2B, 0x1A])
    assert struct.unpack_from("<HH", base, 12) == (1, 0)
    assert struct.unpack_from("<Q", base, 24)[0] == len(base)
    assert struct.unpack_from("<I", base, 16)[0] == uw.crc32_of_file(base)
    import zlib

    assert uw.crc32_of_file(base) == zlib.crc32(base[:16] + b"\0\0\0\0" + base[20:])
    off, size = mf.section(base, uw.TAG_DATA)
    assert off % 64 == 0 and size % 64 == 0 and off + size == len(base)
    for tag in uw.KNOWN_TAGS:
        assert mf.section(base, tag)[0] % 8 == 0


# ------------------------------------------------------------------ half precision


def test_f16_matches_numpy():
    x = np.frombuffer(np.random.default_rng(1).bytes(4 * 20000), dtype=np.float32)
    x = x[np.isfinite(x)]
    with np.errstate(over="ignore"):
        np.testing.assert_array_equal(uw.f32_to_f16_bits(x), x.astype(np.float16).view(np.uint16))


def test_bf16_rounding():
    def bits(v):
        return int(uw.f32_to_bf16_bits(np.array([v], dtype=np.float32).view(np.float32))[0])

    def from_bits(u):
        return np.array([u], dtype=np.uint32).view(np.float32)

    assert bits(1.0) == 0x3F80
    assert bits(from_bits(0x3F808000)) == 0x3F80  # tie, even stays
    assert bits(from_bits(0x3F818000)) == 0x3F82  # tie, odd rounds up
    assert bits(from_bits(0x3F808001)) == 0x3F81
    assert bits(from_bits(0x7F7FFFFF)) == 0x7F80  # rounds to Inf
    assert bits(from_bits(0x7F800001)) & 0x7FC0 == 0x7FC0  # NaN stays (quiet) NaN
    assert bits(-0.0) == 0x8000
    all16 = np.arange(65536, dtype=np.uint32).astype(np.uint16)
    finite = (all16 & 0x7F80) != 0x7F80
    np.testing.assert_array_equal(uw.f32_to_bf16_bits(uw.bf16_bits_to_f32(all16[finite])), all16[finite])


# ------------------------------------------------------------------ header, checksum, sections


def test_header_checks(base):
    assert code_of(b"") == "truncated"
    assert code_of(base[:63]) == "truncated"
    assert code_of(base[:-1]) == "truncated"
    assert code_of(base + b"\0") == "bad_section"
    assert edited(base, 0, "<B", ord("X")) == "bad_magic"
    assert edited(base, 8, "<I", 0x11223344) == "bad_magic"
    assert code_of(mf.mlp_file("f32", _byteorder=">")) == "wrong_endianness"
    assert edited(base, 12, "<H", 2) == "unsupported_version"
    assert edited(base, 12, "<H", 0) == "unsupported_version"
    assert edited(base, 14, "<H", 65535) == "ok"


def test_checksum(base):
    for at in (5 * 8, 100, len(base) // 2, len(base) - 1):
        b = bytearray(base)
        b[at] ^= 1
        assert code_of(bytes(b)) in ("bad_checksum", "bad_magic")
    b = bytearray(base)
    b[16] ^= 0xFF
    assert code_of(bytes(b)) == "bad_checksum"


def test_section_table_checks(base):
    modl = mf.section(base, uw.TAG_MODULE)
    table = struct.unpack_from("<Q", base, 32)[0]
    count = struct.unpack_from("<I", base, 20)[0]
    entry = {tag: table + 32 * i for i in range(count) for tag in [struct.unpack_from("<4s", base, table + 32 * i)[0]]}
    assert edited(base, 20, "<I", 0) == "bad_section"
    assert edited(base, 20, "<I", 65) == "bad_section"
    assert edited(base, 32, "<Q", 68) == "misaligned"
    assert edited(base, 32, "<Q", len(base)) == "truncated"
    assert edited(base, 32, "<Q", 2**64 - 8) == "truncated"
    assert edited(base, entry[b"MODL"] + 8, "<Q", modl[0] + 4) == "misaligned"
    assert edited(base, entry[b"DATA"] + 8, "<Q", mf.section(base, b"DATA")[0] + 8) == "misaligned"
    assert edited(base, entry[b"MODL"] + 16, "<Q", 2**64 - 1) == "truncated"
    assert edited(base, entry[b"NORM"] + 8, "<Q", modl[0]) == "bad_section"  # overlap
    assert edited(base, entry[b"KVAL"], "<4s", b"NORM") == "bad_section"  # duplicate
    assert edited(base, entry[b"MODL"], "<4sI", b"XMOD", 0) == "bad_section"  # MODL missing
    assert edited(base, entry[b"MODL"], "<4s", b"XMOD") == "unknown_required_section"
    assert edited(base, entry[b"MODL"] + 16, "<Q", 7) == "bad_section"


def test_unknown_sections():
    ok = uw.decode(mf.mlp_file("f32", _extra_sections=[(b"XTRA", 0, b"skip me")]))
    assert len(ok.tensors) == 6
    assert code_of(mf.mlp_file("f32", _extra_sections=[(b"XTRA", 1, b"")])) == "unknown_required_section"
    assert code_of(mf.mlp_file("f32", _extra_sections=[(b"XTRA", 2, b"")])) == "ok"  # other flag bits reserved


def test_future_minor_with_longer_entries():
    f = uw.decode(mf.mlp_file("f32", _version=(1, 3), _tensor_entry_size=200))
    assert f.version == (1, 3)
    np.testing.assert_array_equal(f.tensors["mlp.0.weight"], mf.mlp_tensors()["mlp.0.weight"])


# ------------------------------------------------------------------ tensors


def test_tensor_checks(base):
    w1 = mf.tensor_entry(base, "mlp.1.weight")
    b0 = mf.tensor_entry(base, "mlp.0.bias")
    tens = mf.section(base, uw.TAG_TENSORS)[0]
    assert edited(base, w1 + 64, "<I", 7) == "bad_tensor"
    assert edited(base, w1 + 68, "<I", 0) == "bad_tensor"
    assert edited(base, w1 + 68, "<I", 5) == "bad_tensor"
    assert edited(base, w1 + 80, "<I", 1) == "bad_tensor"
    assert edited(base, w1 + 72, "<I", 0) == "bad_tensor"
    assert edited(base, w1 + 96, "<Q", 1020) == "bad_tensor"
    assert edited(base, w1 + 68, "<I4I", 4, *[0xFFFFFFFF] * 4) == "bad_tensor"
    assert edited(base, w1 + 88, "<Q", 2**64 - 64) == "truncated"
    assert edited(base, w1 + 88, "<Q", 64) == "bad_tensor"  # outside DATA
    assert edited(base, w1 + 88, "<Q", mf.tensor_payload_offset(base, "mlp.0.weight")) == "bad_tensor"  # overlap
    assert edited(base, w1 + 88, "<Q", mf.tensor_payload_offset(base, "mlp.1.weight") + 32) == "misaligned"
    assert edited(base, b0, "<12s", b"mlp.0.weight") == "bad_tensor"  # duplicate
    assert edited(base, b0, "<B", 0) == "bad_tensor"
    assert edited(base, b0 + 40, "<B", ord("x")) == "bad_tensor"
    assert edited(base, b0, "<64s", b"a" * 64) == "bad_tensor"
    assert edited(base, b0 + 1, "<B", 0xFF) == "bad_tensor"
    assert edited(base, tens, "<I", 0xFFFFFFFF) == "bad_section"
    assert edited(base, tens + 4, "<I", 100) == "bad_section"
    assert edited(base, tens + 4, "<I", 112) == "bad_section"
    assert edited(base, tens, "<I", 5) == "ok"


@pytest.mark.parametrize("dtype,pattern", [("f32", b"\x00\x00\x80\x7f"), ("f16", b"\x00\x7c"), ("bf16", b"\xc0\x7f")])
def test_non_finite_payload(dtype, pattern):
    data = mf.mlp_file(dtype)
    at = mf.tensor_payload_offset(data, "mlp.0.weight") + 2 * len(pattern)
    with pytest.raises(uw.WeightsError) as e:
        uw.decode(mf.patch(data, at, f"<{len(pattern)}s", pattern))
    assert e.value.code == "non_finite" and "mlp.0.weight" in e.value.message


def test_writer_refuses_bad_input():
    def code(**kw):
        args = dict(module_kind="core")
        args.update(kw)
        tensors = args.pop("tensors", {"a": np.ones(2)})
        with pytest.raises(uw.WeightsError) as e:
            uw.encode(tensors, **args)
        return e.value.code

    assert code(tensors={"x.weight": np.array([70000.0])}, dtype="f16") == "non_finite"  # overflows f16
    assert code(tensors={"x": np.array([np.nan])}) == "non_finite"
    assert code(tensors={"n" * 64: np.ones(1)}) == "invalid_argument"
    assert code(tensors={"": np.ones(1)}) == "invalid_argument"
    assert code(tensors={"s": np.float32(1)}) == "invalid_argument"
    assert code(tensors={"s": np.ones((1, 1, 1, 1, 1))}) == "invalid_argument"
    assert code(tensors={"s": np.ones((0, 2))}) == "invalid_argument"
    assert code(dtype="f64") == "invalid_argument"
    assert code(module_kind="") == "invalid_argument"
    assert code(core_id=2**64) == "invalid_argument"
    assert code(norms={"m": [np.inf]}) == "non_finite"
    assert code(values={"k\0": "v"}) == "invalid_argument"
    assert code(skeleton={"names": ["a", "b"], "parents": [-1, 1]}) == "bad_skeleton"
    assert code(skeleton={"names": ["a", "a"], "parents": [-1, 0]}) == "bad_skeleton"
    assert code(skeleton={"names": ["a"], "parents": [-1], "rotations": [[2, 0, 0, 0]]}) == "bad_skeleton"
    assert uw.encode({"n" * 63: np.ones(1)}, module_kind="core")  # 63 bytes is the limit


# ------------------------------------------------------------------ metadata sections


def test_metadata_checks(base):
    skel = mf.section(base, uw.TAG_SKELETON)[0]
    norm = mf.section(base, uw.TAG_NORMS)[0]
    kval = mf.section(base, uw.TAG_VALUES)[0]
    modl = mf.section(base, uw.TAG_MODULE)[0]
    assert edited(base, modl + 8, "<I", 0) == "bad_section"
    assert edited(base, modl + 8, "<I", 0xFFFFFFF0) == "bad_section"
    assert edited(base, skel, "<I", 0xFFFFFFFF) == "too_many_joints"
    assert edited(base, skel, "<I", 1000) == "bad_section"
    assert edited(base, skel, "<I", 0) == "bad_skeleton"
    assert edited(base, skel + 8, "<i", 3) == "bad_skeleton"
    assert edited(base, skel + 24, "<f", float("nan")) == "non_finite"
    assert edited(base, skel + 84, "<f", 2.0) == "bad_skeleton"
    assert edited(base, base.find(b"left_leg") + 1, "<B", 0xC0) == "bad_section"
    assert edited(base, base.find(b"head"), "<4s", b"hips") == "bad_skeleton"
    assert edited(base, norm, "<I", 0x10000000) == "bad_section"
    assert edited(base, base.find(b"input_std") + 13, "<f", float("-inf")) == "non_finite"
    assert edited(base, kval, "<I", 3) == "bad_section"
    assert edited(base, base.find(b"description") + 3, "<B", 0) == "bad_section"
    dup_norm = uw.encode({}, module_kind="c", norms={"aa": [1.0], "ab": [2.0]})
    assert edited(dup_norm, dup_norm.find(b"ab"), "<2s", b"aa") == "bad_section"
    dup_key = uw.encode({}, module_kind="c", values={"aa": "1", "ab": "2"})
    assert edited(dup_key, dup_key.find(b"ab"), "<2s", b"aa") == "bad_section"
    bad_utf8 = uw.encode({}, module_kind="c", values={"k": "\u00e9"})
    assert edited(bad_utf8, bad_utf8.find("\u00e9".encode()), "<2s", b"\xed\xa0") == "bad_section"  # surrogate


# ------------------------------------------------------------------ MLP convention


def test_mlp_convention(base):
    def chain(data):
        try:
            uw.mlp_layers(uw.decode(data), "mlp")
        except uw.WeightsError as e:
            return e.code
        return "ok"

    acts = base.find(b"relu leaky_relu:0.2 linear")
    assert chain(base) == "ok"
    assert chain(mf.patch(base, mf.tensor_entry(base, "mlp.1.bias") + 6, "<B", ord("x"))) == "missing_tensor"
    assert chain(mf.patch(base, mf.tensor_entry(base, "mlp.1.weight") + 4, "<B", ord("x"))) == "missing_tensor"
    assert chain(mf.patch(base, base.find(b"mlp.activations") + 14, "<B", ord("z"))) == "missing_tensor"
    assert chain(mf.patch(base, acts + 20, "<6s", b"lineax")) == "parse_error"
    assert chain(mf.patch(base, acts + 20, "<6s", b"      ")) == "shape_mismatch"
    assert chain(mf.patch(base, acts + 20, "<6s", b"relu r")) == "shape_mismatch"
    assert chain(mf.patch(base, acts + 16, "<3s", b"0.x")) == "parse_error"
    assert chain(mf.patch(base, acts + 16, "<3s", b"1_0")) == "parse_error"  # Python float() would take it
    assert chain(mf.patch(base, acts, "<4s", b"silu")) == "ok"
    assert chain(open(os.path.join(FIXTURES, "bad_layer_shape.upew"), "rb").read()) == "shape_mismatch"
    f16_bias = mf.mlp_file("f16", dtypes={"mlp.1.bias": "f16"})
    assert chain(f16_bias) == "bad_tensor"
    assert uw.parse_activation("leaky_relu") == ("leaky_relu", 0.01)
    assert uw.parse_activation("elu:0.5") == ("elu", 0.5)
    with pytest.raises(uw.WeightsError):
        uw.parse_activation("relu:1")


# ------------------------------------------------------------------ committed fixtures


def test_committed_fixtures_are_up_to_date():
    for name, data in mf.build_all().items():
        path = os.path.join(FIXTURES, name)
        assert os.path.exists(path), f"{name} missing: run make_fixtures.py"
        with open(path, "rb") as fh:
            assert fh.read() == data, f"{name} is stale: run make_fixtures.py"


@pytest.mark.parametrize("name,where,code", mf.CORRUPT_FIXTURES)
def test_corrupt_fixture_codes(name, where, code):
    with open(os.path.join(FIXTURES, name), "rb") as fh:
        data = fh.read()
    with pytest.raises(uw.WeightsError) as e:
        f = uw.decode(data)
        assert where == "mlp"
        uw.mlp_layers(f, "mlp")
    assert e.value.code == code


@pytest.mark.parametrize("dtype", ["f32", "f16", "bf16"])
def test_io_fixture_matches_float32_forward(dtype):
    w = uw.read(os.path.join(FIXTURES, f"mlp_{dtype}.upew"))
    io = uw.read(os.path.join(FIXTURES, f"mlp_{dtype}_io.upew"))
    h = io.tensors["input"]
    for wt, b, act, p in uw.mlp_layers(w, "mlp"):
        h = h @ wt.T + b
        h = np.where(h > 0, h, 0.0 if act == "relu" else p * h) if act != "linear" else h
    np.testing.assert_allclose(h, io.tensors["expected"], rtol=1e-5, atol=1e-5)
