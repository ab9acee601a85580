"""Imports the modules that register imubench's own dataset adapters."""
from . import (  # noqa: F401
    asl,
    broad,
    oxiod,
    repoimu,
    ridi,
    ronin,
    sassari,
    synthetic,  # noqa: F401
    table,  # noqa: F401
)
