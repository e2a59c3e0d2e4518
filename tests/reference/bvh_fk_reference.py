#!/usr/bin/python3
"""Independent reference for upe's BVH reader: world joint positions of a few
frames of each BVH fixture in tests/data/bvh, in upe's convention (metres,
Y up, facing +Z, +X = character's left).

Written separately from include/upe/io/bvh.hpp on purpose, so a shared mistake
is unlikely:
  * its own tokenizer / parser (a recursive descent over whitespace tokens),
  * Euler angles -> 3x3 matrices (no quaternions), 4x4 homogeneous transforms
    chained from the root, and
  * the unit / axis conversion applied once, to the WORLD positions
    (p_out = scale * M @ p_file), where the C++ converts every local offset and
    conjugates every local rotation. The two agree only if the C++ conjugation
    is right.
The units and axes of each fixture are not inferred here: they are the facts
from shared/data/README.md (CMU units 0.0254/0.45 m, cm for Daz and m21,
metres for bvh11's scaled files, FAIR Z-up facing -Y). Only the "normalised"
ones (FAIR, beemsoft) need the spec rule (docs/CONVENTIONS.md): scale so that
the lower median, over the sampled frames 0, s, 2s, ... (s = ceil(F / 64)), of
the extent along up of all joints (End Sites included) is 1.7 m.

Run:  /usr/bin/python3 tests/reference/bvh_fk_reference.py
Writes tests/data/bvh/fk_expected.csv: fixture,frame,joint,x,y,z
"""

import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "data", "bvh")

CMU_UNIT = 0.0254 / 0.45
Y_UP = np.eye(3)
# FAIR: file +Z is up, file -Y is forward, file +X is left.
# Rows: where each output axis comes from: out.x = file.x, out.y = file.z, out.z = -file.y.
FAIR_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

# fixture -> (scale in metres per unit, or "height" for the 1.7 m rule; axis matrix; up axis in the file)
FIXTURES = {
    "mb2010_01_01": (CMU_UNIT, Y_UP, 1),
    "max_131_01": (CMU_UNIT, Y_UP, 1),
    "max_scaled_131_01": (1.0, Y_UP, 1),
    "daz_acrnn_salsa_01": (0.01, Y_UP, 1),
    "daz_beemsoft_60_09": ("height", Y_UP, 1),
    "m21_walk": (0.01, Y_UP, 1),
    "fair1_dab": ("height", FAIR_Z_UP, 2),
    "fair1_wave_hello": ("height", FAIR_Z_UP, 2),
}
FRAMES = [0, 1, 10, 19]


class Joint:
    def __init__(self, name, parent):
        self.name = name
        self.parent = parent
        self.offset = np.zeros(3)
        self.channels = []


def parse_bvh(path):
    with open(path, "r", newline=None) as f:
        content = f.read()
    head, motion = content.split("MOTION", 1)
    tokens = head.split()
    pos = [0]

    def take():
        t = tokens[pos[0]]
        pos[0] += 1
        return t

    joints = []

    def parse_block(name, parent, is_end):
        j = Joint(name, parent)
        joints.append(j)
        index = len(joints) - 1
        assert take() == "{"
        while True:
            t = take()
            if t == "}":
                return
            if t == "OFFSET":
                j.offset = np.array([float(take()) for _ in range(3)])
            elif t == "CHANNELS":
                n = int(take())
                j.channels = [take() for _ in range(n)]
            elif t == "JOINT":
                parse_block(take(), index, False)
            elif t == "End":
                assert take() == "Site"
                parse_block(j.name + "_end", index, True)
            else:
                raise ValueError("unexpected token " + t)

    assert take() == "HIERARCHY"
    assert take() == "ROOT"
    parse_block(take(), -1, False)

    lines = [l for l in motion.splitlines() if l.strip()]
    assert lines[0].split(":")[0].strip() == "Frames"
    nframes = int(lines[0].split(":")[1])
    data = np.array([[float(x) for x in l.split()] for l in lines[2:]])
    assert data.shape[0] == nframes, (data.shape, nframes)
    return joints, data


def rot(axis, degrees):
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def world_positions(joints, frame_values):
    """File-space world positions by 4x4 matrix chaining."""
    world = []
    k = 0
    for j in joints:
        local = np.eye(4)
        t = j.offset.copy()
        r = np.eye(3)
        for ch in j.channels:
            v = frame_values[k]
            k += 1
            if ch.endswith("position"):
                t["XYZ".index(ch[0])] = v
            else:
                r = r @ rot(ch[0], v)
        local[:3, :3] = r
        local[:3, 3] = t
        world.append(local if j.parent < 0 else world[j.parent] @ local)
    assert k == len(frame_values)
    return np.array([w[:3, 3] for w in world])


def main():
    rows = ["fixture,frame,joint,x,y,z"]
    for fixture, (scale, m, up_axis) in FIXTURES.items():
        joints, data = parse_bvh(os.path.join(DATA, fixture + ".bvh"))
        if scale == "height":
            step = (len(data) + 63) // 64
            extents = sorted(np.ptp(world_positions(joints, data[f])[:, up_axis]) for f in range(0, len(data), step))
            scale = 1.7 / extents[(len(extents) - 1) // 2]
        for f in FRAMES:
            p = world_positions(joints, data[f]) @ m.T * scale
            for j, q in zip(joints, p):
                rows.append("%s,%d,%s,%.7f,%.7f,%.7f" % (fixture, f, j.name, q[0], q[1], q[2]))
        print("%-20s %2d joints, scale %.6f" % (fixture, len(joints), scale))
    out = os.path.join(DATA, "fk_expected.csv")
    with open(out, "w") as f:
        f.write("\n".join(rows) + "\n")
    print("wrote", out, len(rows) - 1, "rows")


if __name__ == "__main__":
    sys.exit(main())
