"""Reader/writer for the upe weights file format v1 (see SPEC.md). numpy only.

    import upe_weights as uw
    uw.write("enc.upew", {"enc.0.weight": w0, "enc.0.bias": b0}, dtype="f16",
             module_kind="core", core_id=0x1234, values={"enc.activations": "linear"})
    f = uw.read("enc.upew")      # raises uw.WeightsError(code, message) on any problem
    f.tensors["enc.0.weight"]    # float32 numpy array, f.dtypes[...] == "f16"

Error codes are the names of the C++ ``upe::ErrorCode`` values, so a test can
check that both readers refuse a file for the same reason.
"""

from __future__ import annotations

import math
import re
import struct
import zlib
from dataclasses import dataclass, field
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

MAGIC = b"UPEWGHTS"
ENDIAN_TAG = 0x1A2B3C4D
VERSION_MAJOR = 1
VERSION_MINOR = 0
HEADER_SIZE = 64
SECTION_ENTRY_SIZE = 32
MAX_SECTIONS = 64
TENSOR_TABLE_HEADER_SIZE = 16
TENSOR_ENTRY_SIZE = 104
TENSOR_NAME_CAPACITY = 64
SECTION_ALIGN = 8
PAYLOAD_ALIGN = 64
FLAG_REQUIRED = 1
MAX_JOINTS = 1024
CHECKSUM_OFFSET = 16

TAG_MODULE = b"MODL"
TAG_TENSORS = b"TENS"
TAG_DATA = b"DATA"
TAG_SKELETON = b"SKEL"
TAG_NORMS = b"NORM"
TAG_VALUES = b"KVAL"
KNOWN_TAGS = (TAG_MODULE, TAG_TENSORS, TAG_DATA, TAG_SKELETON, TAG_NORMS, TAG_VALUES)

DTYPE_CODES = {"f32": 1, "f16": 2, "bf16": 3}
DTYPE_NAMES = {v: k for k, v in DTYPE_CODES.items()}
DTYPE_SIZES = {"f32": 4, "f16": 2, "bf16": 2}
ACTIVATIONS = ("linear", "relu", "leaky_relu", "tanh", "sigmoid", "silu", "elu")


class WeightsError(Exception):
    """A file (or writer input) violates the format. ``code`` is a upe::ErrorCode name."""

    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


def _fail(code: str, message: str):
    raise WeightsError(code, message)


# --------------------------------------------------------------------------- half precision


def f32_to_f16_bits(x) -> np.ndarray:
    """float32 -> IEEE binary16 bit patterns, round to nearest even (numpy's cast)."""
    with np.errstate(over="ignore"):  # overflow to Inf is the defined result; the writer refuses it
        return np.asarray(x, dtype=np.float32).astype(np.float16).view(np.uint16)


def f16_bits_to_f32(bits) -> np.ndarray:
    return np.asarray(bits, dtype=np.uint16).view(np.float16).astype(np.float32)


def f32_to_bf16_bits(x) -> np.ndarray:
    """float32 -> bfloat16 bit patterns, round to nearest even; NaN stays a (quiet) NaN."""
    u = np.ascontiguousarray(x, dtype=np.float32).view(np.uint32).astype(np.uint64)
    rounded = ((u + 0x7FFF + ((u >> 16) & 1)) >> 16).astype(np.uint16)
    is_nan = (u & 0x7FFFFFFF) > 0x7F800000
    quiet_nan = ((u >> 16) | 0x0040).astype(np.uint16)
    return np.where(is_nan, quiet_nan, rounded).astype(np.uint16)


def bf16_bits_to_f32(bits) -> np.ndarray:
    return (np.asarray(bits, dtype=np.uint16).astype(np.uint32) << 16).view(np.float32)


def crc32_of_file(data: bytes) -> int:
    """The header checksum: CRC-32 of the file with the checksum field taken as zero."""
    return zlib.crc32(data[:CHECKSUM_OFFSET] + b"\0\0\0\0" + data[CHECKSUM_OFFSET + 4 :]) & 0xFFFFFFFF


def fix_checksum(data: bytes, byteorder: str = "<") -> bytes:
    """Returns ``data`` with its checksum field recomputed (for tests that edit files)."""
    crc = crc32_of_file(data)
    return data[:CHECKSUM_OFFSET] + struct.pack(byteorder + "I", crc) + data[CHECKSUM_OFFSET + 4 :]


# --------------------------------------------------------------------------- writer


def _align(n: int, a: int) -> int:
    return (n + a - 1) // a * a


def _check_name(name: str, what: str, capacity: Optional[int] = None) -> bytes:
    if not isinstance(name, str):
        _fail("invalid_argument", f"{what} {name!r} is not a str")
    raw = name.encode("utf-8")
    if not raw:
        _fail("invalid_argument", f"{what} is empty")
    if b"\0" in raw:
        _fail("invalid_argument", f"{what} {name!r} contains a NUL byte")
    if capacity is not None and len(raw) >= capacity:
        _fail("invalid_argument", f"{what} {name!r} is {len(raw)} bytes, the maximum is {capacity - 1}")
    return raw


def _str(s: str, E: str) -> bytes:
    raw = s.encode("utf-8")
    if b"\0" in raw:
        _fail("invalid_argument", f"string {s!r} contains a NUL byte")
    return struct.pack(E + "I", len(raw)) + raw


def _encode_payload(name: str, arr: np.ndarray, dtype: str, E: str) -> bytes:
    a32 = np.ascontiguousarray(arr, dtype=np.float32)  # 16-bit types always round from f32
    if dtype == "f32":
        stored = a32
        back = a32
    elif dtype == "f16":
        stored = f32_to_f16_bits(a32)
        back = f16_bits_to_f32(stored)
    else:
        stored = f32_to_bf16_bits(a32)
        back = bf16_bits_to_f32(stored)
    bad = np.flatnonzero(~np.isfinite(back))
    if bad.size:
        i = int(bad[0])
        _fail("non_finite", f"tensor '{name}' element {i} is {float(a32.reshape(-1)[i])!r}, not finite as {dtype}")
    return stored.astype(stored.dtype.newbyteorder(E)).tobytes()


def _tensor_dtype(name: str, dtype: str, dtypes: Mapping[str, str]) -> str:
    d = dtypes.get(name, dtype if name.endswith(".weight") else "f32")
    if d not in DTYPE_CODES:
        _fail("invalid_argument", f"tensor '{name}': unknown dtype {d!r} (use f32, f16 or bf16)")
    return d


def _encode_tensors(tensors, dtype, dtypes, data_offset, E, entry_size):
    """Returns (TENS section bytes, DATA section bytes). Payloads 64-aligned from data_offset."""
    entries = []
    data = bytearray()
    for name in sorted(tensors):
        raw_name = _check_name(name, "tensor name", TENSOR_NAME_CAPACITY)
        arr = np.asarray(tensors[name])
        if not 1 <= arr.ndim <= 4:
            _fail("invalid_argument", f"tensor '{name}' has rank {arr.ndim}, must be 1..4")
        if any(d < 1 for d in arr.shape):
            _fail("invalid_argument", f"tensor '{name}' has an empty dimension {arr.shape}")
        d = _tensor_dtype(name, dtype, dtypes)
        payload = _encode_payload(name, arr, d, E)
        offset = data_offset + len(data)
        shape = list(arr.shape) + [0] * (4 - arr.ndim)
        entry = raw_name.ljust(TENSOR_NAME_CAPACITY, b"\0")
        entry += struct.pack(E + "II4IQQ", DTYPE_CODES[d], arr.ndim, *shape, offset, len(payload))
        entries.append(entry.ljust(entry_size, b"\0"))
        data += payload
        data += b"\0" * (_align(len(data), PAYLOAD_ALIGN) - len(data))
    tens = struct.pack(E + "IIQ", len(entries), entry_size, 0) + b"".join(entries)
    return tens, bytes(data)


def _encode_skeleton(sk: Mapping, E: str) -> bytes:
    names = list(sk["names"])
    n = len(names)
    parents = np.asarray(sk["parents"], dtype=np.int64).reshape(-1)
    offsets = np.asarray(sk.get("offsets", np.zeros((n, 3))), dtype=np.float32).reshape(-1, 3)
    rotations = sk.get("rotations")
    if rotations is None:
        rotations = np.tile(np.array([1, 0, 0, 0], dtype=np.float32), (n, 1))
    rotations = np.asarray(rotations, dtype=np.float32).reshape(-1, 4)
    if not (len(parents) == len(offsets) == len(rotations) == n):
        _fail("invalid_argument", "skeleton names/parents/offsets/rotations lengths differ")
    out = struct.pack(E + "I", n)
    out += parents.astype(np.dtype(E + "i4")).tobytes()
    out += offsets.astype(np.dtype(E + "f4")).tobytes()
    out += rotations.astype(np.dtype(E + "f4")).tobytes()
    out += b"".join(_str(s, E) for s in names)
    _check_skeleton(names, parents, offsets, rotations)  # refuse to write what a reader refuses
    return out


def _encode_norms(norms: Mapping[str, np.ndarray], E: str) -> bytes:
    out = struct.pack(E + "I", len(norms))
    for name in sorted(norms):
        _check_name(name, "norm name")
        v = np.asarray(norms[name], dtype=np.float32).reshape(-1)
        if v.size == 0:
            _fail("invalid_argument", f"norm '{name}' is empty")
        if not np.all(np.isfinite(v)):
            _fail("non_finite", f"norm '{name}' has a non-finite value")
        out += _str(name, E) + struct.pack(E + "I", v.size) + v.astype(np.dtype(E + "f4")).tobytes()
    return out


def _encode_values(values: Mapping[str, str], E: str) -> bytes:
    out = struct.pack(E + "I", len(values))
    for key in sorted(values):
        _check_name(key, "key")
        if not isinstance(values[key], str):
            _fail("invalid_argument", f"value of '{key}' is not a str")
        out += _str(key, E) + _str(values[key], E)
    return out


def encode(
    tensors: Mapping[str, np.ndarray],
    *,
    module_kind: str,
    skeleton_name: str = "",
    core_id: int = 0,
    dtype: str = "f32",
    dtypes: Optional[Mapping[str, str]] = None,
    skeleton: Optional[Mapping] = None,
    norms: Optional[Mapping[str, np.ndarray]] = None,
    values: Optional[Mapping[str, str]] = None,
    _extra_sections: Sequence[Tuple[bytes, int, bytes]] = (),
    _byteorder: str = "<",
    _version: Tuple[int, int] = (VERSION_MAJOR, VERSION_MINOR),
    _tensor_entry_size: int = TENSOR_ENTRY_SIZE,
) -> bytes:
    """The bytes of a weights file. ``dtype`` applies to tensors named ``*.weight``
    (everything else is f32); ``dtypes`` overrides it per tensor name. The
    underscored arguments exist to build test fixtures (unknown sections, a
    big-endian file, other versions, a longer tensor entry of a later minor)."""
    E = _byteorder
    if dtype not in DTYPE_CODES:
        _fail("invalid_argument", f"unknown dtype {dtype!r} (use f32, f16 or bf16)")
    _check_name(module_kind, "module_kind")
    if not 0 <= int(core_id) < 2**64:
        _fail("invalid_argument", f"core_id {core_id} does not fit in 64 bits")

    # Everything but DATA, in file order; DATA goes last once their sizes are known.
    sections: List[Tuple[bytes, int, bytes]] = []
    sections.append((TAG_MODULE, FLAG_REQUIRED, struct.pack(E + "Q", int(core_id)) + _str(module_kind, E) + _str(skeleton_name, E)))
    sections.append((TAG_TENSORS, FLAG_REQUIRED, b""))  # placeholder, filled below
    if skeleton is not None:
        sections.append((TAG_SKELETON, FLAG_REQUIRED, _encode_skeleton(skeleton, E)))
    if norms:
        sections.append((TAG_NORMS, FLAG_REQUIRED, _encode_norms(norms, E)))
    if values:
        sections.append((TAG_VALUES, FLAG_REQUIRED, _encode_values(values, E)))
    sections.extend(_extra_sections)

    count = len(sections) + 1
    table_offset = HEADER_SIZE
    tens_size = TENSOR_TABLE_HEADER_SIZE + len(tensors) * _tensor_entry_size
    pos = _align(table_offset + count * SECTION_ENTRY_SIZE, SECTION_ALIGN)
    offsets = []
    for tag, _, body in sections:
        offsets.append(pos)
        pos = _align(pos + (tens_size if tag == TAG_TENSORS else len(body)), SECTION_ALIGN)
    data_offset = _align(pos, PAYLOAD_ALIGN)
    tens, data = _encode_tensors(tensors, dtype, dtypes or {}, data_offset, E, _tensor_entry_size)
    sections[1] = (TAG_TENSORS, FLAG_REQUIRED, tens)
    sections.append((TAG_DATA, FLAG_REQUIRED, data))
    offsets.append(data_offset)
    file_size = data_offset + len(data)

    out = bytearray(file_size)
    struct.pack_into(E + "IHHIIQQ", out, 8, ENDIAN_TAG, _version[0], _version[1], 0, count, file_size, table_offset)
    out[0:8] = MAGIC
    for i, ((tag, flags, body), off) in enumerate(zip(sections, offsets)):
        struct.pack_into(E + "4sIQQQ", out, table_offset + i * SECTION_ENTRY_SIZE, tag, flags, off, len(body), 0)
        out[off : off + len(body)] = body
    return fix_checksum(bytes(out), E)


def write(path, tensors: Mapping[str, np.ndarray], **kwargs) -> None:
    """Writes a weights file; see ``encode`` for the arguments. Same inputs, same bytes."""
    data = encode(tensors, **kwargs)
    with open(path, "wb") as fh:
        fh.write(data)


# --------------------------------------------------------------------------- reader


@dataclass
class Section:
    tag: bytes
    flags: int
    offset: int
    size: int


@dataclass
class WeightsFile:
    version: Tuple[int, int]
    module_kind: str
    skeleton_name: str
    core_id: int
    tensors: Dict[str, np.ndarray]  # float32, in tensor-table order
    dtypes: Dict[str, str]
    offsets: Dict[str, int]  # absolute payload offsets
    norms: Dict[str, np.ndarray]
    values: Dict[str, str]
    skeleton: Optional[Dict[str, object]]  # names, parents, offsets [n,3], rotations [n,4] (wxyz)
    sections: List[Section] = field(default_factory=list)


class _Cursor:
    """Bounded reads inside one section; running past its end is bad_section."""

    def __init__(self, data: bytes, offset: int, size: int, tag: str):
        self.data, self.pos, self.end, self.tag = data, offset, offset + size, tag

    def take(self, n: int, what: str) -> bytes:
        if n > self.end - self.pos:
            _fail("bad_section", f"section '{self.tag}': {what} at offset {self.pos} runs past the section end")
        b = self.data[self.pos : self.pos + n]
        self.pos += n
        return b

    def u32(self, what: str) -> int:
        return struct.unpack("<I", self.take(4, what))[0]

    def u64(self, what: str) -> int:
        return struct.unpack("<Q", self.take(8, what))[0]

    def str(self, what: str) -> str:
        raw = self.take(self.u32(what), what)
        return _decode_utf8(raw, f"section '{self.tag}': {what}")

    def f32s(self, n: int, what: str) -> np.ndarray:
        return np.frombuffer(self.take(4 * n, what), dtype="<f4").astype(np.float32)


def _decode_utf8(raw: bytes, what: str) -> str:
    if b"\0" in raw:
        _fail("bad_section", f"{what} contains a NUL byte")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        _fail("bad_section", f"{what} is not valid UTF-8")


def _check_header(data: bytes) -> Tuple[Tuple[int, int], int, int]:
    if len(data) < HEADER_SIZE:
        _fail("truncated", f"file is {len(data)} bytes, shorter than the {HEADER_SIZE}-byte header")
    if data[:8] != MAGIC:
        _fail("bad_magic", f"file starts with {data[:8]!r}, not {MAGIC!r}")
    tag = struct.unpack_from("<I", data, 8)[0]
    if tag != ENDIAN_TAG:
        if tag == struct.unpack(">I", struct.pack("<I", ENDIAN_TAG))[0]:
            _fail("wrong_endianness", "file was written big-endian; upe weights are little-endian")
        _fail("bad_magic", f"endianness tag 0x{tag:08x} is neither little- nor big-endian")
    major, minor, _, count, file_size, table_offset = struct.unpack_from("<HHIIQQ", data, 12)
    if major != VERSION_MAJOR:
        _fail("unsupported_version", f"format version {major}.{minor}, this reader supports {VERSION_MAJOR}.x")
    if file_size > len(data):
        _fail("truncated", f"header says {file_size} bytes, the file has {len(data)}")
    if file_size < len(data):
        _fail("bad_section", f"file has {len(data) - file_size} trailing bytes after its declared size {file_size}")
    stored = struct.unpack_from("<I", data, CHECKSUM_OFFSET)[0]
    actual = crc32_of_file(data)
    if stored != actual:
        _fail("bad_checksum", f"checksum 0x{stored:08x} does not match the contents (0x{actual:08x})")
    return (major, minor), count, table_offset


def _read_section_table(data: bytes, count: int, table_offset: int) -> Dict[bytes, Section]:
    if count == 0 or count > MAX_SECTIONS:
        _fail("bad_section", f"section count {count} is not in 1..{MAX_SECTIONS}")
    if table_offset % SECTION_ALIGN:
        _fail("misaligned", f"section table offset {table_offset} is not a multiple of {SECTION_ALIGN}")
    if table_offset > len(data) or count * SECTION_ENTRY_SIZE > len(data) - table_offset:
        _fail("truncated", f"section table at {table_offset} ({count} entries) runs past the end of the file")
    ranges = [(0, HEADER_SIZE, "header"), (table_offset, table_offset + count * SECTION_ENTRY_SIZE, "section table")]
    known: Dict[bytes, Section] = {}
    for i in range(count):
        tag, flags, off, size, _ = struct.unpack_from("<4sIQQQ", data, table_offset + i * SECTION_ENTRY_SIZE)
        name = tag.decode("latin-1")
        align = PAYLOAD_ALIGN if tag == TAG_DATA else SECTION_ALIGN
        if off % align:
            _fail("misaligned", f"section '{name}' offset {off} is not a multiple of {align}")
        if off > len(data) or size > len(data) - off:
            _fail("truncated", f"section '{name}' [{off}, +{size}) runs past the end of the file ({len(data)} bytes)")
        ranges.append((off, off + size, f"section '{name}'"))
        if tag in KNOWN_TAGS:
            if tag in known:
                _fail("bad_section", f"section '{name}' appears twice")
            known[tag] = Section(tag, flags, off, size)
        elif flags & FLAG_REQUIRED:
            _fail("unknown_required_section", f"section '{name}' is required but unknown to this reader")
    ranges.sort(key=lambda r: (r[0], r[1]))
    for a, b in zip(ranges, ranges[1:]):
        if a[1] > b[0]:
            _fail("bad_section", f"{a[2]} and {b[2]} overlap")
    for tag in (TAG_MODULE, TAG_TENSORS, TAG_DATA):
        if tag not in known:
            _fail("bad_section", f"mandatory section '{tag.decode()}' is missing")
    return known


def _read_tensors(data: bytes, tens: Section, data_sec: Section):
    c = _Cursor(data, tens.offset, tens.size, "TENS")
    count = c.u32("tensor count")
    entry_size = c.u32("entry size")
    c.u64("reserved")
    if entry_size < TENSOR_ENTRY_SIZE or entry_size % 8:
        _fail("bad_section", f"tensor entry size {entry_size} is not a multiple of 8 >= {TENSOR_ENTRY_SIZE}")
    if count * entry_size > c.end - c.pos:
        _fail("bad_section", f"tensor table with {count} entries runs past the end of section 'TENS'")
    tensors, dtypes, offsets, spans = {}, {}, {}, []
    for i in range(count):
        entry = c.take(entry_size, "tensor entry")
        raw = entry[:TENSOR_NAME_CAPACITY]
        nul = raw.find(b"\0")
        if nul <= 0 or any(raw[nul:]):
            _fail("bad_tensor", f"tensor entry {i}: name is empty, unterminated or not zero-padded")
        name = _tensor_name(raw[:nul], i)
        code, rank, s0, s1, s2, s3, off, nbytes = struct.unpack_from("<II4IQQ", entry, 64)
        shape = (s0, s1, s2, s3)
        if code not in DTYPE_NAMES:
            _fail("bad_tensor", f"tensor '{name}': unknown dtype {code}")
        dt = DTYPE_NAMES[code]
        if not 1 <= rank <= 4:
            _fail("bad_tensor", f"tensor '{name}': rank {rank} is not in 1..4")
        if any(d == 0 for d in shape[:rank]) or any(d != 0 for d in shape[rank:]):
            _fail("bad_tensor", f"tensor '{name}': bad shape {shape[:rank]} (unused dims {shape[rank:]})")
        elems = math.prod(shape[:rank])
        if nbytes != elems * DTYPE_SIZES[dt]:
            _fail("bad_tensor", f"tensor '{name}': byte size {nbytes} != {elems} elements x {DTYPE_SIZES[dt]}")
        if off % PAYLOAD_ALIGN:
            _fail("misaligned", f"tensor '{name}': payload offset {off} is not a multiple of {PAYLOAD_ALIGN}")
        if off > len(data) or nbytes > len(data) - off:
            _fail("truncated", f"tensor '{name}': payload [{off}, +{nbytes}) runs past the end of the file")
        if off < data_sec.offset or off + nbytes > data_sec.offset + data_sec.size:
            _fail("bad_tensor", f"tensor '{name}': payload [{off}, +{nbytes}) is outside section 'DATA'")
        spans.append((off, off + nbytes, name))
        decoded = _decode_payload(name, data[off : off + nbytes], dt).reshape(shape[:rank])
        tensors.setdefault(name, decoded)
        dtypes.setdefault(name, dt)
        offsets.setdefault(name, off)
    # Overlaps, then duplicate names, after the loop: the same order as the C++ reader.
    names = [n for _, _, n in spans]
    spans.sort()
    for a, b in zip(spans, spans[1:]):
        if a[1] > b[0]:
            _fail("bad_tensor", f"payloads of tensors '{a[2]}' and '{b[2]}' overlap")
    if len(tensors) != len(names):
        dup = min(n for n in tensors if names.count(n) > 1)
        _fail("bad_tensor", f"tensor name '{dup}' appears twice")
    return tensors, dtypes, offsets


def _tensor_name(raw: bytes, index: int) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        _fail("bad_tensor", f"tensor entry {index}: name is not valid UTF-8")


def _decode_payload(name: str, raw: bytes, dt: str) -> np.ndarray:
    if dt == "f32":
        v = np.frombuffer(raw, dtype="<f4").astype(np.float32)
    elif dt == "f16":
        v = f16_bits_to_f32(np.frombuffer(raw, dtype="<u2"))
    else:
        v = bf16_bits_to_f32(np.frombuffer(raw, dtype="<u2"))
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        _fail("non_finite", f"tensor '{name}' element {int(bad[0])} is {float(v[bad[0]])!r}")
    return v


def _read_module(data: bytes, s: Section):
    c = _Cursor(data, s.offset, s.size, "MODL")
    core_id = c.u64("core id")
    kind = c.str("module kind")
    skeleton_name = c.str("skeleton name")
    if not kind:
        _fail("bad_section", "section 'MODL': module kind is empty")
    return core_id, kind, skeleton_name


def _check_skeleton(names, parents, offsets, rotations) -> None:
    """The same rules as upe::validate_skeleton (include/upe/skeleton.hpp)."""
    n = len(names)
    if n == 0:
        _fail("bad_skeleton", "skeleton has no joints")
    if n > MAX_JOINTS:
        _fail("too_many_joints", f"skeleton has {n} joints, the maximum is {MAX_JOINTS}")
    for j in range(n):
        p = int(parents[j])
        if j == 0 and p != -1:
            _fail("bad_skeleton", f"joint 0 ('{names[0]}') must be a root (parent -1), has parent {p}")
        if p < -1 or p >= j:
            _fail("bad_skeleton", f"joint {j} ('{names[j]}') has parent {p}: parents must come before children")
        if not names[j]:
            _fail("bad_skeleton", f"joint {j} has an empty name")
        if not np.all(np.isfinite(offsets[j])) or not np.all(np.isfinite(rotations[j])):
            _fail("non_finite", f"joint {j} ('{names[j]}') has a non-finite rest value")
        q = rotations[j].astype(np.float32)
        len2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
        if not np.float32(0.98) <= len2 <= np.float32(1.02):
            _fail("bad_skeleton", f"joint {j} ('{names[j]}') rest rotation is not a unit quaternion")
    if len(set(names)) != n:
        _fail("bad_skeleton", "a joint name is used twice")


def _read_skeleton(data: bytes, s: Section):
    c = _Cursor(data, s.offset, s.size, "SKEL")
    n = c.u32("joint count")
    if n == 0 or n > MAX_JOINTS:
        _fail("too_many_joints" if n else "bad_skeleton", f"skeleton joint count {n} is not in 1..{MAX_JOINTS}")
    parents = np.frombuffer(c.take(4 * n, "parents"), dtype="<i4").astype(np.int32)
    offsets = c.f32s(3 * n, "rest offsets").reshape(n, 3)
    rotations = c.f32s(4 * n, "rest rotations").reshape(n, 4)
    names = [c.str(f"joint {j} name") for j in range(n)]
    _check_skeleton(names, parents, offsets, rotations)
    return {"names": names, "parents": parents, "offsets": offsets, "rotations": rotations}


def _read_norms(data: bytes, s: Section):
    c = _Cursor(data, s.offset, s.size, "NORM")
    norms = {}
    for _ in range(c.u32("norm count")):
        name = c.str("norm name")
        if not name or name in norms:
            _fail("bad_section", f"section 'NORM': norm name '{name}' is empty or appears twice")
        n = c.u32(f"norm '{name}' length")
        if n == 0:
            _fail("bad_section", f"section 'NORM': norm '{name}' is empty")
        v = c.f32s(n, f"norm '{name}' values")
        if not np.all(np.isfinite(v)):
            _fail("non_finite", f"norm '{name}' has a non-finite value")
        norms[name] = v
    return norms


def _read_values(data: bytes, s: Section):
    c = _Cursor(data, s.offset, s.size, "KVAL")
    values = {}
    for _ in range(c.u32("key/value count")):
        key = c.str("key")
        if not key or key in values:
            _fail("bad_section", f"section 'KVAL': key '{key}' is empty or appears twice")
        values[key] = c.str(f"value of '{key}'")
    return values


def decode(data: bytes) -> WeightsFile:
    """Validates and decodes the bytes of a weights file (raises WeightsError)."""
    data = bytes(data)
    version, count, table_offset = _check_header(data)
    known = _read_section_table(data, count, table_offset)
    core_id, kind, skeleton_name = _read_module(data, known[TAG_MODULE])
    tensors, dtypes, offsets = _read_tensors(data, known[TAG_TENSORS], known[TAG_DATA])
    skeleton = _read_skeleton(data, known[TAG_SKELETON]) if TAG_SKELETON in known else None
    norms = _read_norms(data, known[TAG_NORMS]) if TAG_NORMS in known else {}
    values = _read_values(data, known[TAG_VALUES]) if TAG_VALUES in known else {}
    return WeightsFile(version, kind, skeleton_name, core_id, tensors, dtypes, offsets, norms, values, skeleton,
                       sorted(known.values(), key=lambda s: s.offset))


def read(path) -> WeightsFile:
    with open(path, "rb") as fh:
        return decode(fh.read())


# --------------------------------------------------------------------------- MLP convention


_DECIMAL = re.compile(r"-?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?")


def parse_activation(token: str) -> Tuple[str, float]:
    """'leaky_relu:0.2' -> ('leaky_relu', 0.2); defaults: leaky_relu 0.01, elu 1.0."""
    name, sep, param = token.partition(":")
    if name not in ACTIVATIONS:
        _fail("parse_error", f"unknown activation '{token}'")
    default = {"leaky_relu": 0.01, "elu": 1.0}.get(name)
    if not sep:
        return name, default if default is not None else 0.0
    if default is None:
        _fail("parse_error", f"activation '{name}' takes no parameter ('{token}')")
    # The grammar C++ std::from_chars accepts (no '+', no spaces, no '_'), finite only.
    value = float(param) if _DECIMAL.fullmatch(param) else math.nan
    if not math.isfinite(value):
        _fail("parse_error", f"activation '{token}' has a bad parameter")
    return name, value


def mlp_layers(f: WeightsFile, net: str):
    """[(weight [out,in], bias [out], activation, param)] for network ``net``, checking
    the MLP convention like upe::check_mlp_chain."""
    layers = []
    while f"{net}.{len(layers)}.weight" in f.tensors:
        i = len(layers)
        w, b = f.tensors[f"{net}.{i}.weight"], f.tensors.get(f"{net}.{i}.bias")
        if b is None:
            _fail("missing_tensor", f"'{net}.{i}.bias' is missing")
        if w.ndim != 2 or b.shape != (w.shape[0],):
            _fail("shape_mismatch", f"layer {net}.{i}: weight {w.shape}, bias {b.shape}")
        if f.dtypes[f"{net}.{i}.bias"] != "f32":
            _fail("bad_tensor", f"layer {net}.{i}: bias is {f.dtypes[f'{net}.{i}.bias']}, the format keeps biases f32")
        if layers and layers[-1][0].shape[0] != w.shape[1]:
            _fail("shape_mismatch", f"layer {net}.{i} takes {w.shape[1]} inputs, layer {i - 1} gives {layers[-1][0].shape[0]}")
        layers.append([w, b])
    if not layers:
        _fail("missing_tensor", f"network '{net}' has no tensor '{net}.0.weight'")
    for name in f.tensors:  # a gap in the numbering would silently drop layers
        m = re.fullmatch(re.escape(net) + r"\.([0-9]+)\.(weight|bias)", name)
        if m and int(m.group(1)) >= len(layers):
            _fail("missing_tensor", f"'{name}' exists but '{net}.{len(layers)}.weight' is missing")
    acts = f.values.get(f"{net}.activations")
    if acts is None:
        _fail("missing_tensor", f"key '{net}.activations' is missing")
    tokens = [t for t in acts.split(" ") if t]
    if len(tokens) != len(layers):
        _fail("shape_mismatch", f"'{net}.activations' lists {len(tokens)} activations for {len(layers)} layers")
    return [(w, b) + parse_activation(t) for (w, b), t in zip(layers, tokens)]
