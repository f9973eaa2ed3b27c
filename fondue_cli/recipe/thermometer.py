"""Where the recipe's ``pot_temperature`` comes from: the heat model, the real probe, or both.

* :class:`ModelThermometer` reads the simulated pot's heat model directly;
* :class:`SerialThermometer` reads a PT1000 probe through the serial driver (a real Nano, or
  a `fondue sensor sim` started by hand);
* :class:`FirmwareThermometer` is the whole chain without hardware: the heat model's
  temperature is set on the simulated PT1000 of the firmware-in-the-loop harness (the real
  firmware on a simulated ATmega328P with a simulated MAX31865), and the recipe reads what
  the firmware answers over its serial line, through the same driver as on the real robot;
* :class:`OffThermometer` reads another one off by an offset and a Gaussian noise (a sweep's
  ``thermometer_offset`` and ``thermometer_noise``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from fondue_cli.sensors.probe import Probe
from fondue_cli.sensors.thermal import PotThermalModel


class Thermometer(Protocol):
    name: str

    def read(self) -> float: ...

    def close(self) -> None: ...


class ModelThermometer:
    name = "model"

    def __init__(self, pot: PotThermalModel) -> None:
        self.pot = pot
        self.reads = 0

    def read(self) -> float:
        self.reads += 1
        return self.pot.temperature

    def close(self) -> None:
        pass


class SerialThermometer:
    name = "serial"

    def __init__(self, port: str, clock: Callable[[], float] | None = None) -> None:
        self.probe = Probe(port) if clock is None else Probe(port, clock=clock)
        self.probe.open()
        self.reads = 0

    def read(self) -> float:
        self.reads += 1
        return self.probe.read().celsius

    def close(self) -> None:
        self.probe.close()


class FirmwareThermometer(SerialThermometer):
    """The heat model -> the simulated probe -> the real firmware -> the serial driver."""

    name = "firmware"

    def __init__(self, pot: PotThermalModel) -> None:
        from fondue_cli.sensors.simprobe import SimProbe, build  # lazy: ~20-50 ms, for this thermometer only

        self.pot = pot
        self.sim = SimProbe(build(), temperature=pot.temperature)
        try:
            super().__init__(self.sim.port, clock=self.sim.clock)  # timeouts in the Nano's time
        except BaseException:
            self.sim.kill()
            raise

    def read(self) -> float:
        self.sim.set_temperature(self.pot.temperature)
        return super().read()

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.sim.stop()


class OffThermometer:
    """``read() = inner.read() + offset + n``, ``n ~ N(0, std²)`` from its own seeded
    generator, so the same rollout reads the same sequence of errors."""

    name = "perturbed"

    def __init__(self, inner: Thermometer, offset: float, std: float, seed: int) -> None:
        self.inner = inner
        self.offset = float(offset)
        self.std = float(std)
        self.rng = np.random.default_rng([seed, 7919])
        self.reads = 0

    def read(self) -> float:
        self.reads += 1
        noise = float(self.rng.normal(0.0, self.std)) if self.std > 0 else 0.0
        return self.inner.read() + self.offset + noise

    def close(self) -> None:
        self.inner.close()
