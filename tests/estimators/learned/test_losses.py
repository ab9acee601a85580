"""Every paper loss against a numpy reference written from its formula; finite gradients at 0° and 180°."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from imubench.core import quat as Q
from imubench.estimators.learned.losses import ACOS_EPS, LOSSES, SQRT_EPS, get_loss


def _e(q, p):
    return Q.mul(q, Q.conj(p))


NUMPY_REFERENCE = {
    "qip": lambda q, p: 1 - np.abs(np.sum(q * p, axis=1)),
    "qipa": lambda q, p: np.arccos(np.clip(np.abs(np.sum(q * p, axis=1)), 0, 1 - ACOS_EPS)),
    "qme": lambda q, p: 2 * np.sum(np.abs(_e(q, p)[:, 1:]), axis=1),
    "qmea": lambda q, p: 2 * np.arccos(np.clip(np.abs(_e(q, p)[:, 0]), 0, 1 - ACOS_EPS)),
    "qmeant": lambda q, p: 1 - np.sqrt(np.abs(_e(q, p)[:, 0]) ** 2),
    "incl": lambda q, p: 1 - np.sqrt(np.maximum(_e(q, p)[:, 0] ** 2 + _e(q, p)[:, 3] ** 2, SQRT_EPS)),
    "qsgd": lambda q, p: np.abs(1 - np.abs(_e(q, p)[:, 0])),
    "qsgd2": lambda q, p: np.sqrt(np.maximum(1 - np.sqrt(_e(q, p)[:, 0] ** 2), SQRT_EPS)),
    "qipmse": lambda q, p: np.minimum(np.sum((p - q) ** 2, axis=1), np.sum((p + q) ** 2, axis=1)),
}


def test_every_loss_has_a_reference(random_quats):
    assert set(NUMPY_REFERENCE) == set(LOSSES)


@pytest.mark.parametrize("name", sorted(LOSSES))
def test_loss_matches_numpy(name, random_quats):
    rng = np.random.default_rng(3)
    p = random_quats(rng, 300)
    # small, medium and large errors, exact zero error and exact 180° errors
    angles = np.concatenate([rng.uniform(0, np.pi, 296), [0.0, np.pi, np.pi, 1e-4]])
    axes = rng.normal(size=(300, 3))
    axes[297] = [0, 0, 1]
    q = Q.mul(Q.from_axis_angle(axes, angles), p)
    q[:150] *= -1  # sign flips: the same attitudes
    got = float(get_loss(name)(torch.tensor(q), torch.tensor(p)))
    np.testing.assert_allclose(got, np.mean(NUMPY_REFERENCE[name](q, p)), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", sorted(LOSSES))
def test_loss_sign_invariant_and_zero_at_zero_error(name, random_quats):
    rng = np.random.default_rng(4)
    p = torch.tensor(random_quats(rng, 20))
    q = torch.tensor(Q.mul(Q.from_axis_angle(rng.normal(size=(20, 3)), rng.uniform(0.1, 3, 20)), p.numpy()))
    f = get_loss(name)
    assert float(f(q, p)) == pytest.approx(float(f(-q, p)), rel=1e-12)
    assert float(f(p, p)) < 2e-3  # zero, up to the ε guards (√ε = 1e-3 for qsgd2)
    assert float(f(q, p)) > float(f(p, p))


@pytest.mark.parametrize("name", sorted(LOSSES))
@pytest.mark.parametrize("case", ["zero", "180_x", "180_z", "180_random"])
def test_gradients_finite_at_zero_and_180(name, case, random_quats):
    rng = np.random.default_rng(5)
    p = random_quats(rng, 8)
    axis = {"zero": [1, 0, 0], "180_x": [1, 0, 0], "180_z": [0, 0, 1], "180_random": [0.3, -0.5, 0.8]}[case]
    angle = 0.0 if case == "zero" else np.pi
    q = torch.tensor(Q.mul(Q.from_axis_angle(np.tile(axis, (8, 1)), np.full(8, angle)), p), requires_grad=True)
    loss = get_loss(name)(q, torch.tensor(p))
    loss.backward()
    assert torch.isfinite(loss)
    assert torch.isfinite(q.grad).all(), f"{name} at {case}: {q.grad}"


def test_unknown_loss_lists_valid_names(random_quats):
    with pytest.raises(ValueError, match="qme"):
        get_loss("mse")
    assert get_loss("QME") is LOSSES["qme"] and get_loss("qip-mse") is LOSSES["qipmse"]
