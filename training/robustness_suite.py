#!/usr/bin/python3
"""The exact-ground-truth robustness suite (issue: any human, any file).

For every variant in a suite made by make_variants.py (same world motion as its
take, other rest pose / bone axes / units / axes / channels / joints / names),
runs the product, ``upe-retarget``, both ways:

* variant -> the take's own skeleton (``to_original``): the source is the
  variant, the target the truth file (original.bvh, or the stiffened take for
  ``fewer_spine``);
* the take -> the variant's skeleton (``to_variant``);

and the identity retarget (the take onto its own skeleton, through the whole
pipeline) as the yardstick. Each output is read back with the Python reader and
scored against the exact truth: the root-relative MPJPE of the joints both
skeletons share (the manifest's joint map, End Sites included), divided by the
take's standing height and multiplied by 1.70 m.

    /usr/bin/python3 training/robustness_suite.py --suite DIR [--bin build/examples/upe-retarget]
        [--models models] [--json OUT.json] [--markdown OUT.md] [--only VARIANT ...]

Prints a table (cm on a 1.70 m body) and, with --json, writes every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from typing import Dict, List, Optional

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from upe_train import bvh  # noqa: E402

BODY_M = 1.70


def world(path: str, like: Optional[str] = None):
    """World joints [F, J, 3] (metres, upe's convention) and the joint names. An
    output written in a target file's own units and axes is read with that
    file's conventions (``like``), not re-inferred from the retargeted motion."""
    raw = bvh.read(path)
    res = bvh.resolve(bvh.read(like) if like else raw)
    m = bvh.convert(raw, res, path=path)
    pos, _ = bvh.fk(m)
    return pos, list(raw.skeleton.names), res


def standing_height_m(path: str) -> float:
    _, _, res = world(path)
    return float(res.source_height * res.scale)


def retarget(binary: str, models: str, source: str, target: str, out: str) -> Dict:
    cmd = [binary, source, "--to", target, "-o", out, "--models", models] + (["--verbose"] if READ_OUTPUT_LIKE_TARGET else [])
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        return {"error": (p.stderr or p.stdout).strip().splitlines()[-1] if (p.stderr or p.stdout) else "failed"}
    text = p.stdout
    info = {"source_path": "module", "target_path": "module"}
    for line in text.splitlines():
        if line.startswith("source: module"):
            info["source_path"] = line.split(":", 1)[1].strip()
        if line.startswith("target: module"):
            info["target_path"] = line.split(":", 1)[1].strip()
        if " -> " in line and "frames, root scale" in line:
            left, right = line.split(" -> ", 1)
            info["source_kind"] = left[left.rfind("(") + 1 : left.rfind(",")]
            info["target_kind"] = right[right.find("(") + 1 : right.rfind(",", 0, right.find(")"))]
    return info


# Outputs are read with the target file's conventions (upe-retarget writes a BVH
# in the target's own units and axes); False re-infers them from each output
# (for a tool that writes upe's metres / Y up, as upe-retarget before 2026-12-18).
READ_OUTPUT_LIKE_TARGET = True


def score(out_path: str, target_path: str, truth_path: str, pairs: List[tuple], height_m: float) -> float:
    """Root-relative MPJPE (cm on a 1.70 m body) of the (output joint, truth joint)
    pairs. The output is on the target's skeleton; the truth file has the same
    world motion in its own conventions."""
    out, out_names, _ = world(out_path, like=target_path if READ_OUTPUT_LIKE_TARGET else None)
    truth, truth_names, _ = world(truth_path)
    oi = [out_names.index(a) for a, _ in pairs]
    ti = [truth_names.index(b) for _, b in pairs]
    n = min(out.shape[0], truth.shape[0])
    o = out[:n, oi] - out[:n, :1]
    t = truth[:n, ti] - truth[:n, :1]
    return float(np.linalg.norm(o - t, axis=-1).mean() * 100.0 * BODY_M / height_m)


def run(suite: str, binary: str, models: str, only: Optional[List[str]] = None) -> Dict:
    manifest = json.load(open(os.path.join(suite, "manifest.json")))
    rows = []
    tmp = tempfile.mkdtemp(prefix="upe_suite_")
    identity: Dict[str, float] = {}
    for entry in manifest:
        base = entry["base"]
        if base in identity:
            continue
        orig = os.path.join(suite, base, "original.bvh")
        h = standing_height_m(orig)
        out = os.path.join(tmp, f"{base}_identity.bvh")
        info = retarget(binary, models, orig, orig, out)
        names = bvh.read(orig).skeleton.names
        identity[base] = score(out, orig, orig, [(j, j) for j in names], h) if "error" not in info else float("nan")
        rows.append(dict(base=base, convention=entry["convention"], variant="identity", to_original=identity[base],
                         to_variant=identity[base], **{k: v for k, v in info.items() if k != "error"}))
    for entry in manifest:
        if only and entry["variant"] not in only:
            continue
        base = entry["base"]
        var = os.path.join(suite, entry["file"])
        truth = os.path.join(suite, entry["truth"])
        h = standing_height_m(truth)
        joint_map = {v: t for v, t in entry["joints"].items() if t is not None}
        row = dict(base=base, convention=entry["convention"], variant=entry["variant"])
        # variant -> the take's skeleton: truth joints that the variant has.
        out = os.path.join(tmp, f"{base}_{entry['variant']}_to_original.bvh")
        info = retarget(binary, models, var, truth, out)
        row["to_original"] = (score(out, truth, truth, [(t, t) for t in joint_map.values()], h)
                              if "error" not in info else float("nan"))
        row["to_original_error"] = info.get("error", "")
        row["to_original_paths"] = f"{info.get('source_kind', '?')} -> {info.get('target_kind', '?')}"
        # the take -> the variant's skeleton: variant joints with a truth joint.
        out = os.path.join(tmp, f"{base}_{entry['variant']}_to_variant.bvh")
        info = retarget(binary, models, truth, var, out)
        row["to_variant"] = (score(out, var, var, [(v, v) for v in joint_map], h)
                             if "error" not in info else float("nan"))
        row["to_variant_error"] = info.get("error", "")
        row["to_variant_paths"] = f"{info.get('source_kind', '?')} -> {info.get('target_kind', '?')}"
        row["identity"] = identity[base]
        rows.append(row)
        print(f"{base:24s} {entry['variant']:13s} to_original {row['to_original']:6.2f}  to_variant "
              f"{row['to_variant']:6.2f}  (identity {identity[base]:.2f})  {row['to_original_error']}"
              f"{row['to_variant_error']}", flush=True)
    return dict(rows=rows, identity=identity)


def markdown(result: Dict) -> str:
    bases = sorted(result["identity"])
    variants = []
    for r in result["rows"]:
        if r["variant"] != "identity" and r["variant"] not in variants:
            variants.append(r["variant"])
    by = {(r["base"], r["variant"]): r for r in result["rows"]}
    head = "| variant | " + " | ".join(f"{b}: to take / to variant" for b in bases) + " |"
    lines = [head, "|---|" + "---|" * len(bases)]
    lines.append("| identity (take onto its own skeleton) | " +
                 " | ".join(f"{result['identity'][b]:.2f}" for b in bases) + " |")
    for v in variants:
        cells = []
        for b in bases:
            r = by.get((b, v))
            cells.append("-" if r is None else f"{r['to_original']:.2f} / {r['to_variant']:.2f}")
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", required=True)
    ap.add_argument("--bin", default=os.path.join(HERE, "..", "build", "examples", "upe-retarget"))
    ap.add_argument("--models", default=os.path.join(HERE, "..", "models"))
    ap.add_argument("--json")
    ap.add_argument("--markdown")
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--outputs-in-upe-space", action="store_true",
                    help="the tool writes upe's metres / Y up (older upe-retarget): re-infer each output's conventions")
    a = ap.parse_args(argv)
    global READ_OUTPUT_LIKE_TARGET
    READ_OUTPUT_LIKE_TARGET = not a.outputs_in_upe_space
    result = run(a.suite, a.bin, a.models, a.only)
    table = markdown(result)
    print(table)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
