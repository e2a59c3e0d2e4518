"""Generates the committed weights-format fixtures in tests/data/weights/.

    /usr/bin/python3 weights_format/make_fixtures.py [out_dir]

Everything is derived from integer hashes and exactly-rounded float64 sums
(math.fsum), never from an RNG or BLAS, so the bytes are identical on every
machine and numpy version; test_upe_weights.py checks the committed files are
up to date. See tests/data/weights/README.md for what each file tests.
"""

from __future__ import annotations

import math
import os
import struct
import sys
from typing import Dict

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import upe_weights as uw  # noqa: E402

DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data", "weights")

MLP_SIZES = (12, 16, 16, 5)
MLP_ACTIVATIONS = "relu leaky_relu:0.2 linear"
MLP_CORE_ID = 0x0123456789ABCDEF
IO_BATCH = 8

# Expected outcome of every fixture that is not a plain valid file:
# (file, where the error is detected, upe::ErrorCode name).
#   "parse": WeightsFile::parse / uw.decode fails;  "mlp": parse succeeds, check_mlp_chain("mlp") fails.
CORRUPT_FIXTURES = [
    ("bad_truncated.upew", "parse", "truncated"),
    ("bad_checksum.upew", "parse", "bad_checksum"),
    ("bad_magic.upew", "parse", "bad_magic"),
    ("bad_future_major.upew", "parse", "unsupported_version"),
    ("bad_offset_out_of_bounds.upew", "parse", "truncated"),
    ("bad_misaligned_offset.upew", "parse", "misaligned"),
    ("bad_layer_shape.upew", "mlp", "shape_mismatch"),
    ("bad_nan_weight.upew", "parse", "non_finite"),
    ("bad_big_endian.upew", "parse", "wrong_endianness"),
    ("bad_unknown_required_section.upew", "parse", "unknown_required_section"),
]


def hash_uniform(seed: int, n: int) -> np.ndarray:
    """n values in [-1, 1) with 24-bit resolution from splitmix64: exact in float32."""
    out = np.empty(n, dtype=np.float64)
    x = seed & 0xFFFFFFFFFFFFFFFF
    for i in range(n):
        x = (x + 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF
        z = x
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
        z ^= z >> 31
        out[i] = (z >> 40) / float(1 << 23) - 1.0
    return out


def mlp_tensors(sizes=MLP_SIZES) -> Dict[str, np.ndarray]:
    t = {}
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        scale = 1.0 / math.sqrt(n_in)
        t[f"mlp.{i}.weight"] = (hash_uniform(100 + i, n_out * n_in) * scale).astype(np.float32).reshape(n_out, n_in)
        t[f"mlp.{i}.bias"] = (hash_uniform(200 + i, n_out) * 0.1).astype(np.float32)
    return t


def test_skeleton():
    s = np.float32(math.sqrt(0.5))
    return {
        "names": ["hips", "spine", "head", "left_leg", "right_leg"],
        "parents": [-1, 0, 1, 0, 0],
        "offsets": [[0, 1, 0], [0, 0.25, 0], [0, 0.5, 0.05], [0.1, -0.05, 0], [-0.1, -0.05, 0]],
        "rotations": [[1, 0, 0, 0], [s, 0, s, 0], [1, 0, 0, 0], [0, 1, 0, 0], [1, 0, 0, 0]],
    }


def mlp_file(dtype: str, **overrides) -> bytes:
    args = dict(
        module_kind="topology",
        skeleton_name="test_biped",
        core_id=MLP_CORE_ID,
        dtype=dtype,
        skeleton=test_skeleton(),
        norms={
            "input_mean": hash_uniform(300, 12) * 0.5,
            "input_std": 1.0 + 0.5 * np.abs(hash_uniform(301, 12)),
        },
        values={"mlp.activations": MLP_ACTIVATIONS, "description": f"upe weights test fixture ({dtype})"},
    )
    tensors = overrides.pop("tensors", None) or mlp_tensors()
    args.update(overrides)
    return uw.encode(tensors, **args)


def _activation(name: str, param: float, x: float) -> float:
    if name == "linear":
        return x
    if name == "relu":
        return x if x > 0 else 0.0
    if name == "leaky_relu":
        return x if x > 0 else param * x
    raise ValueError(name)  # the fixture uses only the exactly computable ones


def mlp_reference(f: uw.WeightsFile, x: np.ndarray) -> np.ndarray:
    """float64 forward pass of network 'mlp' with correctly rounded dot products."""
    layers = uw.mlp_layers(f, "mlp")
    out = np.empty((x.shape[0], layers[-1][0].shape[0]), dtype=np.float64)
    for b in range(x.shape[0]):
        h = [float(v) for v in x[b]]
        for w, bias, act, param in layers:
            w64 = w.astype(np.float64)
            h = [_activation(act, param, math.fsum([*(w64[o] * h).tolist(), float(bias[o])])) for o in range(w.shape[0])]
        out[b] = h
    return out


def io_file(weights: bytes) -> bytes:
    f = uw.decode(weights)
    x = (hash_uniform(400, IO_BATCH * MLP_SIZES[0]) * 2.0).astype(np.float32).reshape(IO_BATCH, MLP_SIZES[0])
    y = mlp_reference(f, x).astype(np.float32)
    return uw.encode({"input": x, "expected": y}, module_kind="test_io", values={"network": "mlp"})


def roundtrip_file() -> bytes:
    def steps(n):  # exactly representable in f16 and bf16
        return ((np.arange(n) % 17) - 8) * 0.25

    def tenths(n):  # not representable: exercises rounding
        return np.arange(n) * 0.1 - 0.3

    tensors = {
        "a.rank1": tenths(7).astype(np.float32),
        "b.weight": steps(15).reshape(3, 5),
        "c.weight": steps(24).reshape(2, 3, 4),
        "d.rank4": tenths(12).reshape(2, 1, 3, 2),
        "e.half": tenths(65),
        "f.brain": tenths(33) * 7.0,
    }
    return uw.encode(
        tensors,
        module_kind="preset",
        skeleton_name="tripod \u00e9t\u00e9",
        core_id=0xFEDCBA9876543210,
        dtype="f16",
        dtypes={"c.weight": "bf16", "e.half": "f16", "f.brain": "bf16"},
        skeleton={
            "names": ["root", "a", "b"],
            "parents": [-1, 0, 1],
            "offsets": [[0, 0, 0], [1, 2, 3], [-0.5, 0.25, 0.125]],
            "rotations": [[1, 0, 0, 0], [0, 0, 0, 1], [0.5, 0.5, 0.5, 0.5]],
        },
        norms={"input_mean": [1.5, -2.25, 3.0], "output_std": [0.5]},
        values={"empty": "", "unicode": "na\u00efve \u2603 \u65e5\u672c", "mlp.activations": "relu linear"},
    )


# ------------------------------------------------------------------ byte surgery on valid files


def section(data: bytes, tag: bytes):
    count = struct.unpack_from("<I", data, 20)[0]
    table = struct.unpack_from("<Q", data, 32)[0]
    for i in range(count):
        t, flags, off, size, _ = struct.unpack_from("<4sIQQQ", data, table + 32 * i)
        if t == tag:
            return off, size
    raise KeyError(tag)


def tensor_entry(data: bytes, name: str) -> int:
    """Absolute offset of the tensor-table entry named `name`."""
    off, _ = section(data, uw.TAG_TENSORS)
    count, entry_size = struct.unpack_from("<II", data, off)
    for i in range(count):
        e = off + uw.TENSOR_TABLE_HEADER_SIZE + i * entry_size
        if data[e : e + 64].rstrip(b"\0") == name.encode():
            return e
    raise KeyError(name)


def patch(data: bytes, offset: int, fmt: str, *values, fix_crc: bool = True) -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, *values)
    return uw.fix_checksum(bytes(b)) if fix_crc else bytes(b)


def tensor_payload_offset(data: bytes, name: str) -> int:
    return struct.unpack_from("<Q", data, tensor_entry(data, name) + 88)[0]


def corrupt_fixtures(base: bytes) -> Dict[str, bytes]:
    last = "mlp.2.weight"  # sorted last in the table; its payload ends the file
    out = {}
    out["bad_truncated.upew"] = base[:-100]
    flip = bytearray(base)
    flip[tensor_payload_offset(base, "mlp.1.weight") + 10] ^= 0x20
    out["bad_checksum.upew"] = bytes(flip)
    out["bad_magic.upew"] = patch(base, 0, "<4s", b"UPEX")
    out["bad_future_major.upew"] = patch(base, 12, "<HH", 2, 0)
    beyond = uw._align(len(base), 64) + 4096
    out["bad_offset_out_of_bounds.upew"] = patch(base, tensor_entry(base, last) + 88, "<Q", beyond)
    out["bad_misaligned_offset.upew"] = patch(base, tensor_entry(base, last) + 88, "<Q",
                                              tensor_payload_offset(base, last) + 4)
    bad_shape = mlp_tensors()
    bad_shape["mlp.1.weight"] = bad_shape["mlp.1.weight"][:, :15]  # takes 15 inputs, layer 0 gives 16
    out["bad_layer_shape.upew"] = mlp_file("f32", tensors=bad_shape)
    out["bad_nan_weight.upew"] = patch(base, tensor_payload_offset(base, "mlp.1.weight") + 4 * 7, "<I", 0x7FC00000)
    out["bad_big_endian.upew"] = mlp_file("f32", _byteorder=">")
    out["bad_unknown_required_section.upew"] = mlp_file("f32", _extra_sections=[(b"ZZZZ", uw.FLAG_REQUIRED, b"v2 stuff")])
    return out


# ------------------------------------------------------------------ half-precision reference data


def half_samples() -> np.ndarray:
    """float32 bit patterns covering the f16/bf16 rounding corner cases."""
    s = [0x00000000, 0x80000000, 0x7F800000, 0xFF800000, 0x7FC00000, 0xFFC00000, 0x7F800001, 0x7FA00000,
         0x7F802000, 0xFF801000, 0x7FFFFFFF, 0x7F7FFFFF, 0xFF7FFFFF, 0x00800000, 0x00000001, 0x807FFFFF,
         0x3F800000, 0xBF800000]
    for v in (65504.0, 65519.0, 65519.996, 65520.0, 65536.0, 2.0**-14, 2.0**-24, 2.0**-25, 3 * 2.0**-26, 2.0**-26,
              6.1e-5, 5.96e-8, 1.0 / 3.0, 0.1, 1e-3, 1e10, 3.3895314e38, 3.3961775e38, 3.4e38):
        for sign in (1.0, -1.0):
            s.append(int(np.array([sign * v], dtype=np.float32).view(np.uint32)[0]))
    # f16 midpoints (ties) and their neighbours, over every exponent incl. subnormals.
    h = np.arange(0, 0x7C00, 23, dtype=np.uint32)
    lo = h.astype(np.uint16).view(np.float16).astype(np.float32).astype(np.float64)
    hi = (h + 1).astype(np.uint16).view(np.float16).astype(np.float32).astype(np.float64)
    mid = ((lo + hi) / 2).astype(np.float32).view(np.uint32)
    s += list(mid) + list(mid + 1) + list(mid - 1)
    # bf16 ties and neighbours.
    b = (np.arange(0, 0x7F80, 31, dtype=np.uint32) << 16) | 0x8000
    s += list(b) + list(b + 1) + list(b - 1) + list(b | 0x80000000)
    # Arbitrary patterns (NaN payloads included).
    x = 0x12345678
    for _ in range(1500):
        x = (x * 6364136223846793005 + 1442695040888963407) & 0xFFFFFFFFFFFFFFFF
        s.append(x >> 32)
    return np.array(s, dtype=np.uint32)


def half_files() -> Dict[str, bytes]:
    all16 = np.arange(65536, dtype=np.uint32).astype(np.uint16)
    table = uw.f16_bits_to_f32(all16).view(np.uint32).astype("<u4").tobytes()
    s = half_samples()
    f = s.view(np.float32)
    with np.errstate(over="ignore", invalid="ignore"):
        f16 = uw.f32_to_f16_bits(f)
    bf16 = uw.f32_to_bf16_bits(f)
    samples = struct.pack("<I", len(s)) + s.astype("<u4").tobytes() + f16.astype("<u2").tobytes() + bf16.astype("<u2").tobytes()
    return {"half_f16_to_f32.bin": table, "half_f32_samples.bin": samples}


# ------------------------------------------------------------------ all fixtures


def build_all() -> Dict[str, bytes]:
    files = {}
    for dtype in ("f32", "f16", "bf16"):
        w = mlp_file(dtype)
        files[f"mlp_{dtype}.upew"] = w
        files[f"mlp_{dtype}_io.upew"] = io_file(w)
    files["roundtrip.upew"] = roundtrip_file()
    files["ok_unknown_optional_section.upew"] = mlp_file(
        "f32", _extra_sections=[(b"XTRA", 0, b"a section from the future that v1 readers skip")])
    files["ok_future_minor.upew"] = mlp_file("f32", _version=(1, 7), _tensor_entry_size=uw.TENSOR_ENTRY_SIZE + 16)
    files.update(corrupt_fixtures(files["mlp_f32.upew"]))
    files.update(half_files())
    return files


def main(argv) -> int:
    out_dir = argv[1] if len(argv) > 1 else DEFAULT_OUT
    os.makedirs(out_dir, exist_ok=True)
    for name, data in sorted(build_all().items()):
        with open(os.path.join(out_dir, name), "wb") as fh:
            fh.write(data)
        print(f"{name:40s} {len(data):8d} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
