"""Fixtures for the learned-estimator tests: one torch thread, tiny networks, random quaternions
(short_trial and the moving synthetic trial moving_trial are shared, in tests/conftest.py)."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

#: tiny constructor settings per architecture (same architecture, small widths)
TINY = {
    "modela": dict(window=20, filters=4, lstm=4, dense=8, noise_std=0.0, dropout=0.0),
    "modelb": dict(window=20, lstm=3, dense=8, noise_std=0.0, dropout=0.0),
    "modelc": dict(window=20, filters=4, lstm=4, dense=8, noise_std=0.0),
    "gru": dict(hidden=8, layers=2),
    "grucf": dict(hidden=6),
}


def _random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@pytest.fixture(scope="session")
def random_quats():
    """``random_quats(rng, n)`` -> (n, 4) uniformly random unit quaternions."""
    return _random_quats


@pytest.fixture(scope="session")
def tiny():
    """Tiny constructor settings per architecture."""
    return TINY
