"""What the readers infer about a motion file, as one JSON object: the Python twin
of the C++ tool ``upe-inspect FILE [AMC]`` (same schema, so
training/tests/test_reader_parity.py can compare the two on every file).

    python3 -m upe_train.inspect FILE.bvh
    python3 -m upe_train.inspect FILE.asf FILE.amc

Schema: {"file", "frames", "joints" (End Sites as "<parent>_end"), "up" (the file
axis that became +Y), "forward" (the file axis that became +Z), "facing" (a file
axis or "unknown"), "unit", "scale" (metres per file unit), "height" (file units),
"pelvis" (a joint name or ""), "samples" (the sampled frame indices; [-1] for the
rest pose of a file without frames), "world" (per sample, per joint, [x, y, z] in
the output convention, metres)}. On an error: {"file", "error"} and exit status 1.
"""

from __future__ import annotations

import json
import sys
from typing import Dict, Optional

import numpy as np

from . import asf, bvh


def _report(path: str, motion: bvh.Motion, frames: int) -> Dict:
    res = motion.resolved
    sk = motion.skeleton
    world, _ = bvh.fk(motion)
    return {
        "file": path,
        "frames": int(frames),
        "joints": list(sk.names),
        "up": res.source_up,
        "forward": res.source_forward,
        "facing": res.facing,
        "unit": res.unit_name,
        "scale": float(res.scale),
        "height": float(res.source_height),
        "pelvis": sk.names[res.pelvis] if res.pelvis >= 0 else "",
        "samples": [int(f) for f in res.sample_frames],
        "world": np.asarray(world, np.float64).tolist(),
    }


def inspect_bvh(path: str) -> Dict:
    raw = bvh.read(path)
    res = bvh.resolve(raw)
    rows = [f for f in res.sample_frames if f >= 0] or None  # None: the rest pose
    return _report(path, bvh.convert(raw, res, rows, path), raw.data.shape[0])


def inspect_asf_amc(asf_path: str, amc_path: str) -> Dict:
    m = asf.load(asf_path, amc_path, fps=None, sampled_only=True)
    return _report(asf_path, m, _amc_frame_count(amc_path))


def _amc_frame_count(amc_path: str) -> int:
    with open(amc_path, encoding="utf-8", errors="replace", newline="") as fh:
        return sum(1 for l in asf._lines(fh.read()) if l.isdigit())


def inspect(path: str, amc: Optional[str] = None) -> Dict:
    """The report of one file (an ASF with its AMC); {"file", "error"} on a file
    the readers refuse or whose conventions cannot be inferred."""
    try:
        return inspect_asf_amc(path, amc) if amc else inspect_bvh(path)
    except (ValueError, OSError, KeyError, IndexError) as e:  # KeyError / IndexError: a malformed ASF/AMC
        return {"file": path, "error": str(e) or type(e).__name__}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) not in (1, 2):
        print("usage: python3 -m upe_train.inspect FILE.bvh | FILE.asf FILE.amc", file=sys.stderr)
        return 2
    out = inspect(argv[0], argv[1] if len(argv) == 2 else None)
    print(json.dumps(out))
    return 1 if "error" in out else 0


if __name__ == "__main__":
    sys.exit(main())
