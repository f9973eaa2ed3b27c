"""PT1000 conversions: MAX31865 code <-> resistance <-> temperature (thesis 4.2.3).

The probe's resistance follows the Callendar-Van Dusen equation of IEC 60751, valid from
-200 to 850 degC::

    R(t) = R0 (1 + A t + B t^2)                    for 0 <= t <= 850 degC
    R(t) = R0 (1 + A t + B t^2 + C (t - 100) t^3)  for -200 <= t < 0 degC

with A = 3.9083e-3 /degC, B = -5.775e-7 /degC^2, C = -4.183e-12 /degC^4 and R0 = 1000 ohm
for a PT1000. The MAX31865 measures the ratio of the probe to its reference resistor as a
15-bit code: R = code * R_ref / 2^15, with R_ref = 4300 ohm on the fondue board, so one
code step is 0.131 ohm, about 0.034 degC near 73 degC.

The firmware (hardware/temp_sensor/temp_sensor.ino) computes the same equations in single
precision; the driver recomputes them here in double precision to check every answer.
"""

from __future__ import annotations

import math

A = 3.9083e-3
B = -5.775e-7
C = -4.183e-12
R0_PT1000 = 1000.0
RREF_DEFAULT = 4300.0
FULL_SCALE = 1 << 15  # the MAX31865 ratio code has 15 bits
T_MIN = -200.0
T_MAX = 850.0


def resistance_from_celsius(celsius: float, r0: float = R0_PT1000) -> float:
    """Resistance in ohm of a platinum RTD at ``celsius``, by IEC 60751 (see module doc)."""
    if not T_MIN <= celsius <= T_MAX:
        raise ValueError(f"{celsius} degC is outside IEC 60751's -200 .. 850 degC")
    t = celsius
    ratio = 1.0 + A * t + B * t * t
    if t < 0.0:
        ratio += C * (t - 100.0) * t**3
    return r0 * ratio


def celsius_from_resistance(ohm: float, r0: float = R0_PT1000) -> float:
    """Temperature in degC of a platinum RTD of resistance ``ohm``: the inverse of IEC 60751.

    At or above R0 (0 degC) the quadratic is solved exactly, in the form
    t = 2 x / (A + sqrt(A^2 + 4 B x)) with x = R/R0 - 1, which is the usual
    (-A + sqrt(A^2 - 4 B (1 - R/R0))) / 2B without its cancellation. Below R0 the quartic
    is solved by Newton's method started from that root; it converges to 1e-9 degC in a few
    steps because C is tiny.
    """
    low, high = resistance_from_celsius(T_MIN, r0), resistance_from_celsius(T_MAX, r0)
    if not low * (1 - 1e-5) <= ohm <= high * (1 + 1e-5):  # room for the tables' rounding
        raise ValueError(
            f"{ohm:.3f} ohm is outside {low:.1f} .. {high:.1f} ohm, the -200 .. 850 degC "
            f"range of IEC 60751 for R0 = {r0:g} ohm"
        )
    x = ohm / r0 - 1.0
    t = 2.0 * x / (A + math.sqrt(A * A + 4.0 * B * x))
    if t >= 0.0:
        return t
    for _ in range(20):
        f = r0 * (1.0 + A * t + B * t * t + C * (t - 100.0) * t**3) - ohm
        df = r0 * (A + 2.0 * B * t + C * (4.0 * t - 300.0) * t * t)
        step = f / df
        t -= step
        if abs(step) < 1e-9:
            break
    return t


def resistance_from_code(code: int, rref: float = RREF_DEFAULT) -> float:
    """Resistance in ohm for a 15-bit MAX31865 code: R = code * R_ref / 2^15."""
    if not 0 <= code < FULL_SCALE:
        raise ValueError(f"MAX31865 code {code} is outside 0 .. {FULL_SCALE - 1}")
    return code * rref / FULL_SCALE


def code_from_resistance(ohm: float, rref: float = RREF_DEFAULT) -> int:
    """The 15-bit code an ideal MAX31865 gives for ``ohm``: round(R / R_ref * 2^15), clamped."""
    return max(0, min(FULL_SCALE - 1, round(ohm / rref * FULL_SCALE)))


def celsius_from_code(code: int, rref: float = RREF_DEFAULT, r0: float = R0_PT1000) -> float:
    """Temperature in degC for a MAX31865 code: IEC 60751 inverse of code * R_ref / 2^15."""
    return celsius_from_resistance(resistance_from_code(code, rref), r0)


def code_from_celsius(celsius: float, rref: float = RREF_DEFAULT, r0: float = R0_PT1000) -> int:
    """The code an ideal MAX31865 gives for a PT1000 at ``celsius`` (IEC 60751, rounded)."""
    return code_from_resistance(resistance_from_celsius(celsius, r0), rref)
