"""Imports the modules that register imubench's own dataset adapters."""
from . import synthetic  # noqa: F401
from . import asl, broad, oxiod, repoimu, ridi, ronin, sassari  # noqa: F401
from . import table  # noqa: F401
