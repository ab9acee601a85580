"""Physical constants, SI units.

Two gravities, for two meanings:

- :data:`STANDARD_GRAVITY` is a unit: 1 g, by definition. Use it to convert data recorded or
  specified "in g" (phone APIs such as Core Motion, data sheets, ``acc_bias=0.1g``).
- :data:`NOMINAL_GRAVITY` is a magnitude: the round value imubench takes for local gravity where
  it simulates gravity (the synthetic dataset, the estimator checks), recognises rest by it
  (dataset alignment) or scales by it (learned models' input normalisation). Changing it changes
  the synthetic data and every result computed from it.
"""
from __future__ import annotations

__all__ = ["STANDARD_GRAVITY", "NOMINAL_GRAVITY"]

#: Standard gravity g₀ in m/s², exact (3rd CGPM, 1901): the definition of the unit 'g'.
STANDARD_GRAVITY = 9.80665

#: Nominal local gravity in m/s²: surface gravity ranges about 9.78–9.83 m/s² with latitude and
#: height; 9.81 is within 0.03 of it anywhere people record IMU data.
NOMINAL_GRAVITY = 9.81
