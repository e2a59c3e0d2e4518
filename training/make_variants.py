#!/usr/bin/python3
"""Writes BVH skeleton variants of held-out takes with exactly the original's world motion (a robustness
suite for upe-retarget; see upe_train/variants.py and shared/notes/exact-variants.md).

  /usr/bin/python3 training/make_variants.py --bvh FILE [--bvh FILE ...] --out DIR [--frames N] [--seed S]

Output: DIR/<stem>/original.bvh (frames [0, N) of the take, values exactly as in the file),
DIR/<stem>/<variant>.bvh, DIR/<stem>/<variant>_truth.bvh where the truth is not the original (fewer_spine),
DIR/manifest.json (one entry per written variant: base, convention, variant, file, truth, world {rotation,
scale}: variant world = scale * rotation * truth world, joints: variant joint -> truth joint or null, End Sites
named <parent>_end as upe_train.bvh.parse names them) and DIR/roles.json (the role tables). Every variant is
re-parsed and checked by FK against its truth before the manifest is written (--no-check skips it).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from upe_train import variants as V  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bvh", action="append", required=True, help="a BVH take (repeatable)")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--frames", type=int, default=None, help="keep frames [0, N) (default: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--unit", action="append", type=float, default=None,
                    help="metres per file unit, one per --bvh in order (or one for all); default: the table of "
                         "shipped subsets (upe_train.variants.UNIT_TABLE), else no millimetres/inches variants")
    ap.add_argument("--variants", default=None, help="comma-separated subset of: " + ",".join(V.VARIANTS))
    ap.add_argument("--no-check", action="store_true", help="skip the FK check of every written variant")
    a = ap.parse_args(argv)
    names = a.variants.split(",") if a.variants else None
    for n in names or []:
        if n not in V.VARIANTS:
            ap.error(f"unknown variant {n!r}")
    units = a.unit
    if units and len(units) == 1 and len(a.bvh) > 1:
        units = units * len(a.bvh)
    if units and len(units) != len(a.bvh):
        ap.error("give one --unit, or one per --bvh")
    os.makedirs(a.out, exist_ok=True)
    m = V.make_suite(a.bvh, a.out, frames=a.frames, seed=a.seed, units=units, variants=names, check=not a.no_check)
    print(f"{len(m)} variants of {len(a.bvh)} takes -> {os.path.join(a.out, 'manifest.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
