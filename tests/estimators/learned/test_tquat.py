"""The torch quaternion twin agrees with imubench.core.quat and stays differentiable."""
from __future__ import annotations

import numpy as np
import torch

from imubench.core import quat as Q
from imubench.estimators.learned import tquat


def test_mul_conj_match_numpy(random_quats):
    rng = np.random.default_rng(0)
    p, q = random_quats(rng, 50), random_quats(rng, 50)
    np.testing.assert_allclose(tquat.mul(torch.tensor(p), torch.tensor(q)).numpy(), Q.mul(p, q), atol=1e-12)
    np.testing.assert_allclose(tquat.conj(torch.tensor(p)).numpy(), Q.conj(p), atol=0)


def test_remove_heading_matches_numpy_up_to_sign(random_quats):
    rng = np.random.default_rng(1)
    q = random_quats(rng, 2000)
    # include yaw near ±180° (the a < 0 branch) and exact yaw 180°
    q = np.concatenate([q, Q.mul(Q.from_heading(np.array([np.pi, -np.pi + 1e-3, 3.0])), q[:3])])
    got = tquat.remove_heading(torch.tensor(q), eps=0.0).numpy()
    ref = Q.remove_heading(q)
    dots = np.abs(np.sum(got * ref, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    np.testing.assert_allclose(Q.heading(got), 0.0, atol=1e-7)


def test_remove_heading_gradient_finite_at_gimbal_lock(random_quats):
    # pitch +90°: yaw is undefined; the guarded half-angle still gives finite gradients
    q = torch.tensor([[np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]], dtype=torch.float64, requires_grad=True)
    out = tquat.remove_heading(q)
    out.sum().backward()
    assert torch.isfinite(out).all() and torch.isfinite(q.grad).all()
    assert abs(float(out.detach().norm()) - 1.0) < 1e-6


def test_error_angles_match_metrics(random_quats):
    from imubench.core.metrics import error_angles
    rng = np.random.default_rng(2)
    a, b = random_quats(rng, 100), random_quats(rng, 100)
    ref = error_angles(a, b)
    np.testing.assert_allclose(tquat.inclination_angle(torch.tensor(a), torch.tensor(b)).numpy(), ref["inclination"],
                               atol=1e-7)
    np.testing.assert_allclose(tquat.total_angle(torch.tensor(a), torch.tensor(b)).numpy(), ref["total"], atol=1e-7)


def test_from_gravity_points_up_along_g_without_yaw(random_quats):
    from imubench.core import quat as Q
    from imubench.estimators.learned.tquat import from_gravity
    rng = np.random.default_rng(7)
    q = random_quats(rng, 500)
    up = Q.rotate(Q.conj(q), np.array([0.0, 0.0, 1.0])) * rng.uniform(0.2, 3.0, size=(500, 1))
    out = from_gravity(torch.from_numpy(up)).numpy()
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(Q.heading(out), 0.0, atol=1e-9)
    back = Q.rotate(Q.conj(out), np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(back, up / np.linalg.norm(up, axis=1, keepdims=True), atol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(out * Q.remove_heading(q), axis=1)), 1.0, atol=1e-9)
    # the same attitude as the numpy route: the shortest arc onto up (Q.tilt_from_acc), heading removed
    ref = Q.remove_heading(Q.tilt_from_acc(up))
    np.testing.assert_allclose(np.abs(np.sum(out * ref, axis=1)), 1.0, atol=1e-9)
