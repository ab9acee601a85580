"""What the process pool's fork server loads once for all its workers (Linux).

A spawned worker starts an interpreter, imports the job modules and numba, and initialises
numba's compiler state before its first job can load a cached kernel: ~0.8 s of CPU, paid by
every worker. The fork server (:func:`imubench.runner.executors.pool_context`) imports this
module once; each worker forked from it starts with all of that done, and only loads the
kernels its jobs call.
"""
from __future__ import annotations

import json
import os

from ..estimators.classical._common import tilt_q0
from . import execute  # noqa: F401 - the job modules a worker runs (what the fork server is for)
from .executors import SERVER_ENV_RESTORE

__all__ = ["warm", "restore_environment"]


def warm() -> None:
    """Import numba and initialise its compiler state by calling one small cached kernel. Never
    raises: the fork server must come up whatever happens here (an exception would break every
    pool of the run); a worker meets the same problem in its first job, which reports it."""
    try:
        tilt_q0(0.0, 0.0, 1.0)
    except Exception:  # noqa: BLE001 - see above
        pass


def restore_environment() -> None:
    """Put back the environment variables the server was started with in place of the parent's
    (:func:`imubench.runner.executors._launch_server`: its import path), so that the workers and
    whatever they start see the parent's environment."""
    saved = os.environ.pop(SERVER_ENV_RESTORE, None)
    for key, value in (json.loads(saved) if saved else {}).items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


restore_environment()
warm()
