"""The thermometer's hostile input (issue 15, item 13): a temperature that is no number, and a
serial port where nothing answers (it took ~10 s: three times the 3 s boot wait)."""

from __future__ import annotations

import os
import pty
import tty

import pytest

from fondue_cli.sensors import probe as probe_module
from fondue_cli.sensors.probe import Probe, ProbeTimeout


@pytest.mark.parametrize("value", ["nan", "NaN", "inf", "-inf", "1e400", "900"])
def test_sensor_sim_refuses_a_temperature_that_is_not_one(value, run_cli):
    res = run_cli("sensor", "sim", "--temperature", value)
    assert res.code == 2 and "--temperature" in res.err and "internal error" not in res.err


def test_simprobe_refuses_nan_before_starting_the_harness(tmp_path):
    from fondue_cli.sensors.simprobe import SimError, SimProbe

    class NoBuild:  # never used: the check comes first
        harness = tmp_path / "missing-harness"

    with pytest.raises(SimError, match="within -200 .. 850"):
        SimProbe(NoBuild(), temperature=float("nan"))


def test_a_silent_port_gives_up_after_one_boot_wait(monkeypatch):
    master, slave = pty.openpty()  # a port where nothing answers
    tty.setraw(slave)
    opened = []
    real = probe_module.serial.Serial

    def counting(*args, **kwargs):
        opened.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(probe_module.serial, "Serial", counting)
    try:
        p = Probe(os.ttyname(slave), timeout=0.2, retries=2, boot_timeout=0.4)
        with pytest.raises(ProbeTimeout) as caught:
            p.read()
        p.close()
    finally:
        os.close(slave)
        os.close(master)
    assert len(opened) == 1  # not once per retry: 3 x the boot wait before
    message = str(caught.value)
    assert "no answer to ID" in message and "within 0.4 s of opening the port" in message
    assert "does it run the fondue firmware?" in message
