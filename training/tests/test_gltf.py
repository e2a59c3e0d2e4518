"""glTF characters: .glb parsing, bind pose, module skeletons, mocap transfer."""
import os

import numpy as np
import pytest

from conftest import DATA
from upe_train import anchor, bvh, characters, conventions, gltf

GLB = os.path.join(DATA, "gltf_characters")
WALK = os.path.join(DATA, "cmu_mocap/m21_reduced_60fps/walk.bvh")


def test_glb_bind_pose_and_node_rest():
    cm = gltf.skin_skeleton(gltf.read_glb(os.path.join(GLB, "CesiumMan.glb")))
    assert len(cm.names) == 19 and cm.parents[0] == -1 and all(p < i for i, p in enumerate(cm.parents))
    assert cm.bind_vs_rest().max() < 1e-4  # CesiumMan: node rest == bind, and Y up after its root matrix
    p = cm.positions
    assert p[cm.names.index("Skeleton_neck_joint_2"), 1] > 1.1 and p[cm.names.index("leg_joint_L_5"), 1] < 0.05
    wiz = gltf.skin_skeleton(gltf.read_glb(os.path.join(GLB, "Quaternius_Wizard.glb")))
    assert wiz.bind_vs_rest().max() > 0.5  # the Wizard's node rest is not its bind pose (data README)


@pytest.mark.parametrize("name", sorted(characters.CHARACTERS))
def test_character_skeleton_is_one_tree_with_the_correspondence(name):
    sk, nodes, B = characters.skeleton(name, DATA)
    assert sk.parents[0] == -1 and all(0 <= p < i for i, p in enumerate(sk.parents) if i > 0)
    assert len(nodes) == sk.joint_count and np.allclose(B @ np.swapaxes(B, -1, -2), np.eye(3), atol=1e-5)
    assert anchor.identify(sk.names) == name
    W = anchor.body_weights(sk.names, sk.parents, conventions.rest_positions(sk.parents, sk.offsets), name)
    assert np.allclose(W.sum(1), 1)
    P = conventions.rest_positions(sk.parents, sk.offsets)
    lh = anchor.source_joint(sk.names, name, "left", "hip")
    assert P[lh, 0] > P[anchor.source_joint(sk.names, name, "right", "hip"), 0]  # +X is the left


def test_transfer_copies_bone_directions():
    m = bvh.load(WALK)
    m = bvh.Motion(m.skeleton, m.rotations[:30], m.root[:30], m.fps)
    sk, _, _ = characters.skeleton("Quaternius_Robot", DATA)
    c = characters.transfer(m, sk, characters.CHARACTERS["Quaternius_Robot"])
    P, Ps = bvh.fk(c)[0], bvh.fk(m)[0]
    u = lambda v: v / np.linalg.norm(v, axis=-1, keepdims=True)  # noqa: E731
    for a, b, sa, sb in (("UpperArm.L", "LowerArm.L", "LeftArm", "LeftForeArm"),
                         ("UpperLeg.R", "LowerLeg.R", "RightUpLeg", "RightLeg")):
        i, s = sk.names.index, m.skeleton.index
        assert np.abs(u(P[:, i(b)] - P[:, i(a)]) - u(Ps[:, s(sb)] - Ps[:, s(sa)])).max() < 1e-6
