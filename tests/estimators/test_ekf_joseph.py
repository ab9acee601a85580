"""The EKF's shared Joseph-form helper (both the accelerometer and the heading update end in it)
equals the dense textbook update; the noise defaults live in one place."""
import numpy as np
import pytest

from imubench.estimators.classical.ekf import DEFAULTS, EKF, EKF9D, _joseph


@pytest.mark.parametrize("nz", [1, 3])
def test_joseph_helper_equals_the_dense_update(nz):
    rng = np.random.default_rng(nz)
    A = rng.normal(size=(7, 7))
    P = A @ A.T + np.eye(7)
    K = rng.normal(size=(7, 3))
    H = np.zeros((3, 4))
    H[:nz] = rng.normal(size=(nz, 4))
    x = np.r_[rng.normal(size=4), rng.normal(size=3) * 1e-3]
    y = np.r_[rng.normal(size=nz), np.zeros(3 - nz)]
    r = 0.37
    Hf = np.zeros((nz, 7))
    Hf[:, :4] = H[:nz]
    Kf = K[:, :nz]
    I_KH = np.eye(7) - Kf @ Hf
    P_want = I_KH @ P @ I_KH.T + r * Kf @ Kf.T
    x_want = x + Kf @ y[:nz]
    x_want[:4] /= np.linalg.norm(x_want[:4])
    xs, Ps = x.copy(), P.copy()
    _joseph(xs, Ps, K, H, nz, r, y, np.zeros((7, 4)), np.zeros((7, 7)))
    assert np.allclose(Ps, P_want, rtol=1e-13, atol=1e-13) and np.array_equal(Ps, Ps.T)
    assert np.allclose(xs, x_want, rtol=1e-14, atol=1e-15)


def test_noise_defaults_in_one_place():
    assert EKF9D.param_defaults() == {**DEFAULTS, "backend": "numba", "q0": None}
    assert EKF.param_defaults() == {k: v for k, v in EKF9D.param_defaults().items() if k != "mag_noise"}
