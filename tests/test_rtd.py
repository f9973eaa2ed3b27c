"""IEC 60751 conversions of the PT1000 probe (fondue_cli.sensors.rtd), against the standard's
own table and the MAX31865 datasheet's, not against the formula they implement."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fondue_cli.sensors import rtd

# IEC 60751 reference table for Pt100 (R0 = 100 ohm), ohm to 2 decimals
IEC_60751_PT100 = [
    (-200, 18.52), (-100, 60.26), (-50, 80.31), (0, 100.00), (20, 107.79), (50, 119.40),
    (73, 128.22), (100, 138.51), (180, 168.48), (200, 175.86), (300, 212.05),
    (500, 280.98), (850, 390.48),
]

# MAX31865 datasheet table 9 (PT100, R_ref = 400 ohm): degC, ohm, ADC code (decimal)
MAX31865_TABLE_9 = [(300, 212.05, 17371), (400, 247.09, 20242), (500, 280.98, 23018)]


@pytest.mark.parametrize(("celsius", "ohm"), IEC_60751_PT100)
def test_resistance_matches_the_iec_table(celsius: float, ohm: float) -> None:
    assert rtd.resistance_from_celsius(celsius, r0=100.0) == pytest.approx(ohm, abs=0.005)
    assert rtd.resistance_from_celsius(celsius) == pytest.approx(10 * ohm, abs=0.05)  # PT1000


@pytest.mark.parametrize(("celsius", "ohm"), IEC_60751_PT100)
def test_temperature_from_the_iec_table(celsius: float, ohm: float) -> None:
    # 0.005 ohm of table rounding is at most 0.014 degC
    assert rtd.celsius_from_resistance(ohm, r0=100.0) == pytest.approx(celsius, abs=0.015)


@pytest.mark.parametrize(("celsius", "ohm", "code"), MAX31865_TABLE_9)
def test_code_matches_the_max31865_table(celsius: float, ohm: float, code: int) -> None:
    assert rtd.code_from_resistance(ohm, rref=400.0) == code
    assert rtd.celsius_from_code(code, rref=400.0, r0=100.0) == pytest.approx(celsius, abs=0.02)


@given(st.floats(min_value=-200.0, max_value=850.0))
def test_inverse_is_exact_both_sides_of_zero(celsius: float) -> None:
    ohm = rtd.resistance_from_celsius(celsius)
    assert rtd.celsius_from_resistance(ohm) == pytest.approx(celsius, abs=1e-9)


def test_continuous_and_monotonic_through_zero() -> None:
    below, above = rtd.resistance_from_celsius(-1e-6), rtd.resistance_from_celsius(1e-6)
    assert below < rtd.R0_PT1000 < above
    assert above - below == pytest.approx(2e-6 * rtd.A * rtd.R0_PT1000, rel=1e-3)
    assert rtd.celsius_from_resistance(rtd.R0_PT1000) == 0.0


def test_adc_step_near_the_fondue_temperature() -> None:
    code = rtd.code_from_celsius(73.0)
    assert code == 9771  # 1282.228 ohm * 2^15 / 4300 ohm
    step = rtd.celsius_from_code(code + 1) - rtd.celsius_from_code(code)
    assert step == pytest.approx(0.0344, abs=0.0005)


def test_out_of_range_is_refused() -> None:
    with pytest.raises(ValueError, match="IEC 60751"):
        rtd.resistance_from_celsius(900.0)
    with pytest.raises(ValueError, match="IEC 60751"):
        rtd.celsius_from_resistance(100.0)  # a PT100 read as a PT1000: -200 degC is 185 ohm
    with pytest.raises(ValueError, match="code"):
        rtd.resistance_from_code(1 << 15)
    assert rtd.code_from_resistance(1e6) == (1 << 15) - 1  # an open probe saturates
