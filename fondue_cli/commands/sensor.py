"""`fondue sensor read|sim`: the fondue's PT1000 thermometer (thesis 4.2.3).

`read` asks the probe on a serial port for the temperature, once or every --interval
seconds; `sim` starts a simulated probe (the real firmware on a simulated Nano) and prints
its port, so that the whole chain can be tried without hardware.
"""

from __future__ import annotations

import json
import sys
import threading
import time

import click

from fondue_cli.commands.suggest import SuggestingGroup
from fondue_cli.sensors.probe import Probe, ProbeError, Reading


@click.group("sensor", cls=SuggestingGroup)
def sensor() -> None:
    """The fondue's PT1000 thermometer: read it, or simulate one."""


def _show(reading: Reading, as_json: bool, stamp: bool) -> None:
    if as_json:
        click.echo(json.dumps(reading.as_dict()))
    else:
        when = time.strftime("%H:%M:%S  ", time.localtime(reading.time)) if stamp else ""
        click.echo(f"{when}{reading.celsius:.3f} °C  ({reading.resistance_ohm:.3f} ohm, "
                   f"code {reading.code})")
    if reading.implausible:
        click.echo(f"warning: implausible jump of {reading.jump_c:+.3f} °C since the last "
                   f"plausible reading on {reading.port}: check the probe's contacts",
                   err=True)


@sensor.command("read")
@click.option("--port", required=True,
              help="Serial port of the probe, e.g. /dev/ttyUSB0 or /dev/serial/by-id/...")
@click.option("--json", "as_json", is_flag=True,
              help="Print a JSON object (celsius, resistance_ohm, code, time, ...) per reading.")
@click.option("--watch", is_flag=True, help="Read every --interval seconds until Ctrl-C.")
@click.option("--interval", type=click.FloatRange(min=0.1), default=1.0, show_default=True,
              help="Seconds between readings with --watch.")
@click.option("--timeout", type=click.FloatRange(min=0.1), default=1.0, show_default=True,
              help="Seconds to wait for each answer.")
@click.option("--retries", type=click.IntRange(min=0), default=2, show_default=True,
              help="How often a timed-out or garbled request is sent again.")
def read(port: str, as_json: bool, watch: bool, interval: float, timeout: float,
         retries: int) -> None:
    """Read the fondue's temperature from the probe on PORT."""
    probe = Probe(port, timeout=timeout, retries=retries)
    try:
        if not watch:
            _show(probe.read(), as_json, stamp=False)
            return
        while True:  # errors are shown and the next reading tried: the port may come back
            started = time.monotonic()
            try:
                _show(probe.read(), as_json, stamp=True)
            except ProbeError as err:
                for diagnostic in err.diagnostics:
                    click.echo(str(diagnostic), err=True)
            time.sleep(max(0.0, interval - (time.monotonic() - started)))
    except KeyboardInterrupt:
        if not watch:
            raise
    finally:
        probe.close()


class _Celsius(click.FloatRange):
    """A finite temperature in the PT1000's range: click's FloatRange lets NaN through
    (every comparison with NaN is false, so NaN is never "out of range")."""

    def convert(self, value, param, ctx):
        v = super().convert(value, param, ctx)
        if v != v:
            self.fail(f"{value!r} is not a temperature (a number from -200 to 850 °C)", param, ctx)
        return v


@sensor.command("sim")
@click.option("--temperature", type=_Celsius(-200.0, 850.0), default=20.0,
              show_default=True, help="Temperature of the simulated PT1000, °C.")
@click.option("--fault", type=click.Choice(["open", "short"]),
              help="Start with an open (unplugged) or shorted probe.")
def sim(temperature: float, fault: str | None) -> None:
    """Run a simulated probe and print its port; Ctrl-C stops it.

    The real firmware runs on a simulated Nano with a simulated MAX31865 and PT1000; its
    serial port is a pseudo-terminal whose path is the first line printed. Lines typed on
    stdin change the simulation: `temp 73`, `fault open`, `fault short`, `fault none`.
    The firmware and the simulator are built on first use (needs Debian's gcc-avr,
    avr-libc, binutils-avr, arduino-core-avr, libsimavr-dev, libelf-dev, pkg-config).
    """
    # lazy: the simulator's process tools, ~20-50 ms, for `sensor sim` only
    from fondue_cli.sensors.simprobe import SimError, SimProbe, build

    probe = SimProbe(build(), temperature=temperature, fault=fault, realtime=True)
    try:
        click.echo(probe.port)
        click.echo(f"simulated PT1000 at {temperature:g} °C{' (' + fault + ')' if fault else ''}"
                   f" on {probe.port}; type `temp C` or `fault open|short|none`, Ctrl-C stops",
                   err=True)

        def forward() -> None:
            for line in sys.stdin:
                if line.strip():
                    try:
                        click.echo(probe.command(line.strip()), err=True)
                    except SimError as err:
                        click.echo(str(err), err=True)

        threading.Thread(target=forward, daemon=True).start()
        code = probe.wait()
        raise SimError(f"the simulated probe stopped: "
                       f"{probe.violations[-1] if probe.violations else f'exit status {code}'}",
                       probe.stderr_tail() or None)
    except KeyboardInterrupt:
        pass
    finally:
        probe.stop()
