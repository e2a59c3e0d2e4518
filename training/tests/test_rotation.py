"""6D convention of include/upe/rotation.hpp, with expected values worked out by hand."""

import numpy as np
import torch

from upe_train import rotations as r


def test_6d_is_first_two_columns():
    # Rz(90 deg): columns (0,1,0), (-1,0,0), (0,0,1) -> r6 = [0,1,0, -1,0,0]
    R = r.axis_rotation("Z", np.pi / 2)
    assert np.allclose(r.matrix_to_6d(R), [0, 1, 0, -1, 0, 0], atol=1e-15)
    # Rx(90 deg): columns (1,0,0), (0,0,1), (0,-1,0) -> [1,0,0, 0,0,1]
    assert np.allclose(r.matrix_to_6d(r.axis_rotation("X", np.pi / 2)), [1, 0, 0, 0, 0, 1], atol=1e-15)


def test_gram_schmidt_order():
    # a1 = (2,0,0) -> b1 = (1,0,0); a2 = (1,3,0) -> b2 = (0,1,0) after removing b1; b3 = b1 x b2 = (0,0,1)
    assert np.allclose(r.matrix_from_6d([2, 0, 0, 1, 3, 0]), np.eye(3))
    # a1 = (0,0,1), a2 = (1,0,1): b1 = z, b2 = x, b3 = z x x = y; R columns z, x, y
    R = r.matrix_from_6d([0, 0, 1, 1, 0, 1])
    assert np.allclose(R, [[0, 1, 0], [0, 0, 1], [1, 0, 0]])
    # degenerate -> identity (as in C++)
    assert np.allclose(r.matrix_from_6d([0, 0, 0, 1, 0, 0]), np.eye(3))
    t = r.matrix_from_6d_torch(torch.tensor([[0.0, 0, 1, 1, 0, 1]]))
    assert np.allclose(t.numpy()[0], R)


def test_quaternion_formulas():
    # q = (cos 45, 0, 0, sin 45) = Rz(90): quat_to_matrix must equal axis_rotation
    q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    assert np.allclose(r.quat_to_matrix(q), r.axis_rotation("Z", np.pi / 2))
    R = r.euler_to_matrix(np.array([30.0, -50.0, 120.0]), "ZXY")
    for q in (r.matrix_to_quat(R), r.matrix_to_quat_fast(R)):
        assert q[0] >= 0 and np.allclose(r.quat_to_matrix(q), R)


def test_euler_order_is_file_order():
    R = r.euler_to_matrix(np.array([90.0, 90.0, 0.0]), "ZYX")  # Rz(90) @ Ry(90)
    assert np.allclose(R, r.axis_rotation("Z", np.pi / 2) @ r.axis_rotation("Y", np.pi / 2))
    assert np.allclose(R @ [0, 0, 1], [0, 1, 0])  # Ry takes z to x, Rz takes x to y
