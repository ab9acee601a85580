"""Fixtures for the training tests: one torch thread (short_trial is shared, in tests/conftest.py)."""
from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)
