"""The fondue's sensors: the PT1000 temperature probe (thesis 4.2.1 and 4.2.3).

- :mod:`~fondue_cli.sensors.rtd`: IEC 60751 conversions, MAX31865 code <-> ohm <-> degC
- :mod:`~fondue_cli.sensors.probe`: the serial driver (:class:`Probe`, :class:`Reading`)
- :mod:`~fondue_cli.sensors.simprobe`: the real firmware on a simulated Nano, for trying
  the chain without hardware and for the tests
- `fondue sensor read|sim` is :mod:`fondue_cli.commands.sensor`
"""

from fondue_cli.sensors.probe import (
    Identity,
    PortGone,
    Probe,
    ProbeError,
    ProbeFault,
    ProbeGarbled,
    ProbeTimeout,
    Reading,
)

__all__ = ["Identity", "PortGone", "Probe", "ProbeError", "ProbeFault", "ProbeGarbled",
           "ProbeTimeout", "Reading"]
