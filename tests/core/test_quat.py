"""Quaternion maths against scipy.spatial.transform.Rotation (scipy is scalar-last)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imubench.core import quat as Q


def sp(q):
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def wxyz(r):
    q = r.as_quat()[..., [3, 0, 1, 2]]
    return q


@pytest.fixture
def rand():
    rng = np.random.default_rng(1)
    return Q.normalize(rng.normal(size=(200, 4))), Q.normalize(rng.normal(size=(200, 4))), rng.normal(size=(200, 3))


def same_rot(a, b, tol=1e-12):
    return np.all(np.abs(np.abs(np.sum(a * b, axis=-1)) - 1) < tol)


def test_mul_matches_scipy_composition(rand):
    p, q, _ = rand
    assert same_rot(Q.mul(p, q), wxyz(sp(p) * sp(q)))


def test_conj_is_inverse(rand):
    p, _, _ = rand
    assert same_rot(Q.conj(p), wxyz(sp(p).inv()))
    assert np.allclose(Q.mul(p, Q.inv(p)), [1, 0, 0, 0])


def test_rotate_matches_scipy(rand):
    p, _, v = rand
    assert np.allclose(Q.rotate(p, v), sp(p).apply(v), atol=1e-12)


def test_matrix_roundtrip_and_scipy(rand):
    p, _, _ = rand
    R = Q.to_matrix(p)
    assert np.allclose(R, sp(p).as_matrix(), atol=1e-12)
    back = Q.from_matrix(R)
    assert same_rot(back, p) and np.all(back[:, 0] >= 0)


def test_axis_angle_matches_scipy(rand):
    p, _, _ = rand
    axis, angle = Q.to_axis_angle(p)
    assert np.allclose(axis * angle[:, None], sp(p).as_rotvec(), atol=1e-10)
    assert same_rot(Q.from_axis_angle(axis, angle), p)


def test_exp_rotvec_matches_scipy_and_small_angles():
    rv = np.array([[0.3, -0.2, 0.1], [1e-12, 0, 0], [0, 0, 0], [0, 3.0, 0]])
    assert same_rot(Q.exp_rotvec(rv), wxyz(Rotation.from_rotvec(rv)))


def test_integrate_gyro_constant_rate_is_exact():
    w = np.array([0.0, 0.0, 0.5])  # rad/s about z
    gyr = np.tile(w, (101, 1))
    q = Q.integrate_gyro([1, 0, 0, 0], gyr, 0.01)
    # sample k has rotated by 0.5 * 0.01 * k rad
    expected = Q.from_axis_angle([0, 0, 1], 0.005 * np.arange(101))
    assert same_rot(q, expected, 1e-12)


def test_scan_mul_equals_sequential_product(rand):
    p, _, _ = rand
    seq = [p[0]]
    for k in range(1, len(p)):
        seq.append(Q.mul(seq[-1], p[k]))
    assert np.allclose(Q.scan_mul(p), np.array(seq), atol=1e-12)


def test_heading_and_remove_heading_match_scipy_euler(rand):
    p, _, _ = rand
    yaw, pitch, roll = sp(p).as_euler("ZYX").T
    assert np.allclose(Q.heading(p), yaw, atol=1e-10)
    yf = Q.remove_heading(p)
    assert np.allclose(Q.heading(yf), 0, atol=1e-10)
    _, pitch2, roll2 = sp(yf).as_euler("ZYX").T
    assert np.allclose(pitch2, pitch, atol=1e-10) and np.allclose(roll2, roll, atol=1e-10)


def test_from_two_vectors_including_antiparallel():
    a = np.array([[1.0, 2, 3], [0, 0, -1], [0, 0, 1]])
    b = np.array([[0.0, 0, 1], [0, 0, 1], [0, 0, 1]])
    q = Q.from_two_vectors(a, b)
    assert np.allclose(Q.rotate(q, a / np.linalg.norm(a, axis=1, keepdims=True)), b, atol=1e-12)


def test_tilt_from_acc_turns_the_specific_force_onto_up():
    rng = np.random.default_rng(5)
    acc = rng.normal(size=(50, 3)) * 9.8
    q = Q.tilt_from_acc(acc)
    up = Q.rotate(q, acc / np.linalg.norm(acc, axis=1, keepdims=True))
    assert np.allclose(up, Q.UP, atol=1e-12)
    assert np.allclose(Q.tilt_from_acc(acc[0]), q[0])  # one sample broadcasts like many


def test_slerp_matches_scipy():
    from scipy.spatial.transform import Slerp
    rng = np.random.default_rng(3)
    q0, q1 = Q.normalize(rng.normal(size=(2, 4)))
    u = np.linspace(0, 1, 11)
    ours = Q.slerp(np.tile(q0, (11, 1)), np.tile(q1, (11, 1)), u)
    ref = Slerp([0, 1], sp(np.stack([q0, q1])))(u)
    assert same_rot(ours, wxyz(ref), 1e-10)


def test_normalize_zero_is_nan_not_identity():
    assert np.all(np.isnan(Q.normalize(np.zeros(4))))
