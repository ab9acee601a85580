"""The EKF's generated scalar steps (imubench/estimators/classical/_ekf_steps.py): the module is
what tools/gen_ekf_steps.py writes, and each step equals the dense textbook equations of ekf.py's
docstring (the filterpy path's own numpy helpers); the noise defaults live in one place."""
import runpy
from pathlib import Path

import numpy as np
import pytest

from imubench.estimators.classical import _ekf_steps as steps
from imubench.estimators.classical import ekf as ekf_mod
from imubench.estimators.classical.ekf import DEFAULTS, EKF, EKF9D

GENERATOR = Path(__file__).resolve().parents[2] / "tools" / "gen_ekf_steps.py"
IU = np.triu_indices(7)


def pack(x: np.ndarray, P: np.ndarray) -> tuple[float, ...]:
    """The steps' state tuple: x (7,), then P's upper triangle row by row."""
    return tuple(float(v) for v in np.r_[x, P[IU]])


def unpack(s) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(s)
    P = np.zeros((7, 7))
    P[IU] = s[7:]
    return s[:7], P + np.triu(P, 1).T


def random_state(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(7, 7)) * 0.1
    q = rng.normal(size=4)
    return np.r_[q / np.linalg.norm(q), rng.normal(size=3) * 1e-3], A @ A.T + 0.01 * np.eye(7)


def test_module_is_what_the_generator_writes():
    main = runpy.run_path(str(GENERATOR))["main"]
    assert main(["--check"]) == 0


@pytest.mark.parametrize("nz", [1, 3])
def test_covariance_update_is_the_joseph_form_for_any_gain(nz):
    """The generated end of an update, ``P − K Cᵀ + (K S − C) Kᵀ``, equals
    ``(I − K H) P (I − K H)ᵀ + r K Kᵀ`` for an arbitrary gain ``K``, not only the optimal one
    (the short form ``P − K Cᵀ`` fails this): a gain computed with rounding errors is still
    propagated as the Joseph form propagates it."""
    joseph = runpy.run_path(str(GENERATOR))["joseph"]
    rng = np.random.default_rng(nz)
    A = rng.normal(size=(7, 7))
    P = A @ A.T + np.eye(7)
    H = np.zeros((nz, 7))
    H[:, :4] = rng.normal(size=(nz, 4))
    r = 0.37
    C = P @ H.T
    S = H @ C + r * np.eye(nz)
    K = rng.normal(size=(7, nz))  # not C S⁻¹
    names = {f"p{i}{j}": P[i, j] for i in range(7) for j in range(i, 7)}
    names.update({f"k{i}{m}": K[i, m] for i in range(7) for m in range(nz)})
    names.update({f"c{i}{m}": C[i, m] for i in range(7) for m in range(nz)})
    names.update({f"s{i}{m}": S[i, m] for i in range(nz) for m in range(nz)})
    names.update({f"y{m}": 0.0 for m in range(nz)})
    names.update(w=0.5, qx=0.5, qy=-0.5, qz=0.5, bx=0.0, by=0.0, bz=0.0)
    ent = lambda prefix, i, m: (1, f"{prefix}{i}{m}")  # noqa: E731
    lines = joseph(nz, [[ent("k", i, m) for m in range(nz)] for i in range(7)],
                   [[ent("c", i, m) for m in range(nz)] for i in range(7)],
                   [[ent("s", i, m) for m in range(nz)] for i in range(nz)])
    exec("import math\n" + "\n".join(line[4:] for line in lines), names)
    I_KH = np.eye(7) - K @ H
    want = I_KH @ P @ I_KH.T + r * K @ K.T
    got = np.array([[names[f"p{min(i, j)}{max(i, j)}"] for j in range(7)] for i in range(7)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert not np.allclose(P - K @ C.T, want, rtol=1e-6, atol=1e-6)


def test_initial_state_layout():
    x, P = unpack(steps.initial_state(0.5, 0.5, -0.5, 0.5, 0.0025, 1e-6))
    np.testing.assert_array_equal(x, [0.5, 0.5, -0.5, 0.5, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(P, np.diag([0.0025] * 4 + [1e-6] * 3))


@pytest.mark.parametrize("seed", [0, 1])
def test_predict_equals_the_dense_equations(seed):
    x, P = random_state(seed)
    gyr, h, sg, sb = np.array([0.3, -1.2, 0.7]), 0.01, 0.02, 1e-3
    q, b = x[:4], x[4:]
    d = ekf_mod._delta(gyr - b, h)
    xi = ekf_mod._xi(q)
    F = np.eye(7)
    F[:4, :4] = ekf_mod._right(d)
    F[:4, 4:] = -0.5 * h * xi
    Qm = np.zeros((7, 7))
    Qm[:4, :4] = 0.25 * h * sg ** 2 * xi @ xi.T
    Qm[4:, 4:] = sb ** 2 * h * np.eye(3)
    qn = ekf_mod._right(d) @ q
    xs, Ps = unpack(steps.predict(pack(x, P), *gyr, h, sg, sb))
    np.testing.assert_allclose(xs, np.r_[qn / np.linalg.norm(qn), b], rtol=0, atol=1e-15)
    np.testing.assert_allclose(Ps, F @ P @ F.T + Qm, rtol=1e-13, atol=1e-16)


def joseph(x, P, H, z, hx, R):
    """filterpy's update (Joseph form), then q renormalised."""
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    x = x + K @ (z - hx)
    I_KH = np.eye(7) - K @ H
    x[:4] /= np.linalg.norm(x[:4])
    return x, I_KH @ P @ I_KH.T + K @ R @ K.T


@pytest.mark.parametrize("seed", [0, 1])
def test_accel_update_equals_the_dense_equations(seed):
    x, P = random_state(seed)
    z = np.array([0.2, -0.3, 0.9])
    z /= np.linalg.norm(z)
    r = 0.05
    x_want, P_want = joseph(x, P, ekf_mod._h_jac(x[:4], 0.0, 1.0), z, ekf_mod._h_vec(x[:4], 0.0, 1.0)[:, 0],
                            r * np.eye(3))
    xs, Ps = unpack(steps.accel_update(pack(x, P), *z, r))
    np.testing.assert_allclose(xs, x_want, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Ps, P_want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("seed", [0, 1])
def test_heading_update_equals_the_dense_equations(seed):
    x, P = random_state(seed)
    m = np.array([0.4, 0.3, -0.8])
    m /= np.linalg.norm(m)
    rm = 0.02
    psi, H, n2 = ekf_mod._heading_terms(x[:4], m)
    x_want, P_want = joseph(x, P, H, np.zeros(1), np.array([psi]), np.array([[rm / n2]]))
    xs, Ps = unpack(steps.heading_update(pack(x, P), *m, rm))
    np.testing.assert_allclose(xs, x_want, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Ps, P_want, rtol=1e-12, atol=1e-15)


def test_heading_update_skips_a_vertical_field():
    x, P = random_state(2)
    w, qx, qy, qz = x[:4]
    # the earth vertical in the sensor frame, q* ⊗ e_z ⊗ q: no horizontal part to take a heading from
    up = np.array([2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), w * w - qx * qx - qy * qy + qz * qz])
    s = pack(x, P)
    assert steps.heading_update(s, *up, 0.02) == s


def test_noise_defaults_in_one_place():
    assert EKF9D.param_defaults() == {**DEFAULTS, "backend": "numba", "q0": None}
    assert EKF.param_defaults() == {k: v for k, v in EKF9D.param_defaults().items() if k != "mag_noise"}
