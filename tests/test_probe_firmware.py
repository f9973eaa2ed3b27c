"""The PT1000 probe end to end: the real firmware ELF on a simulated ATmega328P (simavr),
a simulated MAX31865 and PT1000, and the driver and CLI talking to it through a pty with
pyserial. The firmware and the harness are built once per session; each test starts its
own simulator. Without the toolchain these tests skip, naming the Debian packages; with
CI=true they fail instead.
"""

from __future__ import annotations

import json
import os
import pty
import queue
import signal
import subprocess
import sys
import threading
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

import pytest
import serial

from fondue_cli.sensors import rtd
from fondue_cli.sensors.probe import PortGone, Probe, ProbeFault, ProbeGarbled, ProbeTimeout
from fondue_cli.sensors.simprobe import (
    DEBIAN_PACKAGES,
    Build,
    FirmwareOptions,
    SimProbe,
    ToolchainMissing,
    build,
)


@pytest.fixture(scope="session")
def cache_home(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An XDG_CACHE_HOME of this session: the build is tested from scratch, once."""
    return tmp_path_factory.mktemp("xdg-cache")


def _build(options: FirmwareOptions, cache_home: Path) -> Build:
    try:
        return build(options, cache_dir=cache_home / "fondue")
    except ToolchainMissing as err:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must have the probe toolchain: {err}")
        pytest.skip(f"probe toolchain missing: {err}")


@pytest.fixture(scope="session")
def firmware(cache_home: Path) -> Build:
    return _build(FirmwareOptions(), cache_home)


@pytest.fixture
def sim(firmware: Build) -> Iterator[SimProbe]:
    """One simulator per test; the test fails if the firmware broke the datasheet."""
    probe = SimProbe(firmware, temperature=20.0)
    yield probe
    code = probe.stop()
    assert not probe.violations, probe.violations
    assert code == 0, probe.stderr_tail()


@pytest.fixture
def probe(sim: SimProbe) -> Iterator[Probe]:
    """The driver on the simulator's port, its timeouts in the simulated Nano's time."""
    with Probe(sim.port, timeout=1.0, clock=sim.clock) as p:
        yield p


def _raw(port: str) -> serial.Serial:
    """The port opened as a terminal would, past the boot banner."""
    ser = serial.Serial(port, 115200, timeout=0.5)
    for _ in range(10):  # the Nano boots when the port opens: ask until it answers
        ser.write(b"ID\n")
        if ser.readline().startswith(b"OK ID"):
            ser.timeout = 2.0
            return ser
    raise AssertionError(f"no ID answer on {port}")


def _ask(ser: serial.Serial, line: bytes) -> str:
    ser.write(line)
    return ser.readline().decode().strip()


def _celsius(answer: str) -> float:
    """The temperature of an ``OK GET t=... r=... code=...`` answer."""
    assert answer.startswith("OK GET t="), answer
    return float(answer.split()[2][2:])


def _lines(stream: IO[str], count: int, timeout: float = 20.0) -> list[str]:
    """``count`` lines from a child's pipe, failing (not hanging) if they do not come."""
    got: queue.Queue[str] = queue.Queue()

    def pump() -> None:
        for _ in range(count):
            got.put(stream.readline())

    threading.Thread(target=pump, daemon=True).start()
    try:
        return [got.get(timeout=timeout) for _ in range(count)]
    except queue.Empty:
        raise AssertionError(f"fewer than {count} lines within {timeout} s") from None


@pytest.fixture
def ctrl_c_reaches_children() -> Iterator[None]:
    """Children started in the test are interrupted by SIGINT even when this process was
    started with SIGINT ignored (e.g. a background job of a shell without job control): exec
    keeps an ignored signal ignored, but resets a handled one to its default."""
    if signal.getsignal(signal.SIGINT) != signal.SIG_IGN:
        yield
        return
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _interrupt(proc: subprocess.Popen[str]) -> str:
    """Ctrl-C for a child; its stderr. One that does not stop within 10 s fails the test and
    is killed, not left running (with its simulator) after it."""
    proc.send_signal(signal.SIGINT)
    try:
        return proc.communicate(timeout=10)[1]
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise


def _fondue(*args: str, env: dict[str, str] | None = None,
            timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "fondue_cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


# ---- accuracy ------------------------------------------------------------------------


@pytest.mark.parametrize("celsius", [-50.0, 0.0, 20.0, 73.0, 100.0, 180.0])
def test_reading_agrees_with_iec_60751(sim: SimProbe, probe: Probe, celsius: float) -> None:
    sim.set_temperature(celsius)
    reading = probe.read()
    assert reading.celsius == pytest.approx(celsius, abs=0.05)  # one ADC step is 0.034 degC
    assert reading.code == rtd.code_from_celsius(celsius)
    assert reading.resistance_ohm == pytest.approx(rtd.resistance_from_celsius(celsius), abs=0.07)


def test_driver_conversion_matches_firmware(sim: SimProbe, probe: Probe) -> None:
    worst = 0.0
    for celsius in range(-95, 300, 15):
        sim.set_temperature(celsius + 0.37)
        reading = probe.read()
        worst = max(worst, abs(rtd.celsius_from_code(reading.code) - reading.celsius))
        assert rtd.resistance_from_code(reading.code) == pytest.approx(
            reading.resistance_ohm, abs=0.0015)
    assert worst <= 0.002, f"firmware and driver differ by {worst:.4f} degC"


def test_identity(probe: Probe) -> None:
    ident = probe.identify()
    assert (ident.name, ident.version) == ("fondue-temp", "1.0.0")
    assert (ident.rref, ident.r0, ident.wires, ident.filter_hz) == (4300, 1000, 2, 50)
    assert ident.chip_ok


def test_three_wire_60_hz_build(cache_home: Path) -> None:
    options = FirmwareOptions(wires=3, filter_hz=60)
    with SimProbe(_build(options, cache_home), temperature=73.0) as sim, \
            Probe(sim.port, clock=sim.clock) as probe:
        ident = probe.identify()
        assert (ident.wires, ident.filter_hz) == (3, 60)
        assert probe.read().celsius == pytest.approx(73.0, abs=0.05)
    assert not sim.violations and sim.returncode == 0


def test_harness_catches_a_miswired_firmware(cache_home: Path) -> None:
    """A firmware built for 3 wires on a 2-wire probe breaks the setup: exit status 3."""
    sim = SimProbe(_build(FirmwareOptions(wires=3), cache_home), probe_wires=2)
    with pytest.raises(PortGone):
        Probe(sim.port, retries=0).read()
    assert sim.wait(5.0) == 3
    assert "3-wire" in sim.violations[0]


# ---- faults --------------------------------------------------------------------------


@pytest.mark.parametrize(("fault", "celsius", "name"), [
    ("open", 20.0, "OPEN"), ("short", 20.0, "SHORT"), (None, 400.0, "HIGH"),
    (None, -150.0, "LOW"), ("nochip", 20.0, "NOCHIP")])
def test_fault_is_a_typed_error_then_clears(sim: SimProbe, probe: Probe, fault: str | None,
                                            celsius: float, name: str) -> None:
    sim.set_fault(fault)
    sim.set_temperature(celsius)
    with pytest.raises(ProbeFault) as caught:
        probe.read()
    assert caught.value.fault == name
    assert caught.value.port == sim.port
    assert sim.port in str(caught.value) and "hint:" in str(caught.value)
    if name in ("HIGH", "LOW"):
        assert "-100 .. 300 °C" in str(caught.value)  # the window the firmware was built with
    sim.set_fault(None)
    sim.set_temperature(73.0)
    assert probe.read().celsius == pytest.approx(73.0, abs=0.05)


def test_faults_latch_until_cleared(sim: SimProbe) -> None:
    with _raw(sim.port) as ser:
        sim.set_fault("open")
        assert _ask(ser, b"GET\n") == "ERR GET FAULT OPEN status=0xA0"
        sim.set_fault(None)  # the probe is back, but the converter remembers
        assert _ask(ser, b"GET\n").startswith("ERR GET FAULT OPEN")
        assert _ask(ser, b"CLEAR\n") == "OK CLEAR"
        assert _celsius(_ask(ser, b"GET\n")) == pytest.approx(20.0, abs=0.05)


def test_fault_through_the_cli(sim: SimProbe) -> None:
    sim.set_fault("short")
    result = _fondue("sensor", "read", "--port", sim.port, "--json")
    assert result.returncode == 1
    assert "probe fault SHORT" in result.stderr and "Traceback" not in result.stderr
    assert result.stdout == ""
    sim.set_fault(None)
    result = _fondue("sensor", "read", "--port", sim.port, "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["celsius"] == pytest.approx(20.0, abs=0.05)
    assert data["code"] == rtd.code_from_celsius(20.0)
    assert data["resistance_ohm"] == pytest.approx(1077.935, abs=0.07)


# ---- robustness ----------------------------------------------------------------------


def test_garbage_and_long_lines_do_not_break_the_next_get(sim: SimProbe) -> None:
    with _raw(sim.port) as ser:
        assert _ask(ser, b"\xff\x00\x9b[2J\n") == "ERR LINE BADBYTE"
        assert _ask(ser, b"G" * 300 + b"\n") == "ERR LINE TOOLONG max=31"
        assert _ask(ser, b"fetch\n") == "ERR LINE UNKNOWN FETCH"
        assert _celsius(_ask(ser, b"  get \r\n")) == pytest.approx(20.0, abs=0.05)
        ser.write(b"GARBAGE WITHOUT NEWLINE")  # left in the firmware's line buffer
    with Probe(sim.port, clock=sim.clock) as probe:  # which the driver clears when it opens the port
        assert probe.read().celsius == pytest.approx(20.0, abs=0.05)


def test_burst_of_requests_is_answered_one_at_a_time(sim: SimProbe) -> None:
    before = int(sim.status()["conversions"])
    with _raw(sim.port) as ser:  # 8 requests in one write (32 bytes, within the Nano's buffer)
        ser.write(b"GET\n" * 8)
        answers = [ser.readline().decode().strip() for _ in range(8)]
    assert [round(_celsius(a)) for a in answers] == [20] * 8, answers
    with Probe(sim.port, clock=sim.clock) as probe:  # 4 threads sharing one driver
        readings: list[float] = []

        def worker() -> None:
            for _ in range(5):
                readings.append(probe.read().celsius)

        threads = [threading.Thread(target=worker) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
    assert len(readings) == 20 and all(abs(c - 20.0) < 0.05 for c in readings)
    assert int(sim.status()["conversions"]) - before == 28  # one conversion per request


def test_a_hung_probe_times_out_then_recovers(sim: SimProbe, probe: Probe) -> None:
    sim.pause()
    probe.retries = 0
    with pytest.raises(ProbeTimeout) as caught:
        probe.read()
    message = str(caught.value)
    assert f"no answer to GET from the probe on {sim.port} within 1.0 s" in message
    assert "send ID" in message
    sim.resume()
    assert probe.read().celsius == pytest.approx(20.0, abs=0.05)


def _stopped_for(pid: int, seconds: float) -> threading.Timer:
    """SIGSTOP the process now and SIGCONT it ``seconds`` later: a machine so loaded that
    it gives the simulator no CPU at all for that long."""
    os.kill(pid, signal.SIGSTOP)
    timer = threading.Timer(seconds, os.kill, (pid, signal.SIGCONT))
    timer.start()
    return timer


def test_a_starved_simulator_is_waited_for_in_its_own_time(firmware: Build) -> None:
    """The boot wait (``boot_timeout``) is measured on the simulated Nano's clock: a harness
    that gets no CPU for 1.5 s is not timed out by a 1 s boot wait, as it is on the wall
    clock, where a loaded machine would fail a firmware that did nothing wrong."""
    with SimProbe(firmware, temperature=73.0) as sim:
        timer = _stopped_for(sim.pid, 1.5)
        with pytest.raises(ProbeTimeout, match=r"no answer to ID .* within 1\.0 s of opening"):
            Probe(sim.port, boot_timeout=1.0, retries=0).open()  # the wall clock
        timer.join()
        timer = _stopped_for(sim.pid, 1.5)
        try:
            with Probe(sim.port, boot_timeout=1.0, retries=0, clock=sim.clock) as probe:
                assert probe.identity is not None and probe.identity.name == "fondue-temp"
                assert probe.read().celsius == pytest.approx(73.0, abs=0.05)
        finally:
            timer.join()
    assert not sim.violations and sim.returncode == 0


def test_a_hung_nano_still_times_out_on_its_own_clock(sim: SimProbe) -> None:
    """A firmware that never answers is not hidden by the simulated clock: a paused MCU
    (its cycles stand still) counts its pause in wall time, as a hung Nano's host does."""
    sim.pause()
    probe = Probe(sim.port, boot_timeout=0.5, retries=0, clock=sim.clock)
    with pytest.raises(ProbeTimeout, match=r"no answer to ID .* within 0\.5 s of opening"):
        probe.open()
    sim.resume()
    with probe:
        assert probe.read().celsius == pytest.approx(20.0, abs=0.05)


def test_an_answer_in_time_counts_when_the_driver_reads_it_late(sim: SimProbe,
                                                                probe: Probe) -> None:
    """A loaded machine may leave the driver off the CPU past its deadline while the probe
    answered in time: the answer in the port's buffer is read, not called a timeout. Here
    the driver's first look at its clock after the GET comes 1.5 s of the Nano's time after
    the request (its deadline is 1 s; a conversion takes 80 ms)."""
    seen: list[float] = []

    def late_clock() -> float:
        t = sim.clock()
        if len(seen) == 1:  # the first look after the request: the driver was not running
            while t < seen[0] + 1.5:
                time.sleep(0.02)
                t = sim.clock()
        seen.append(t)
        return t

    probe.retries = 0  # one GET: it is answered, or this is a ProbeTimeout
    probe.clock = late_clock
    assert probe.read().celsius == pytest.approx(20.0, abs=0.05)
    assert len(seen) >= 2 and seen[1] >= seen[0] + 1.5  # the deadline had passed


def test_killed_mid_read_is_a_clear_error_then_the_port_comes_back(
        firmware: Build, tmp_path: Path) -> None:
    link = tmp_path / "ttyFONDUE"  # a stable name, as /dev/serial/by-id/... is
    probe = Probe(str(link), timeout=2.0, retries=2)
    first = SimProbe(firmware, temperature=20.0, link=link)
    try:
        assert probe.read().celsius == pytest.approx(20.0, abs=0.05)
        first.pause()  # the next GET stays unanswered...
        outcome: list[BaseException | None] = []
        reader = threading.Thread(target=lambda: outcome.append(_raises(probe.read)))
        reader.start()
        time.sleep(0.3)
        first.kill()  # ...until the cable is pulled
        reader.join(10.0)
        assert not reader.is_alive(), "the driver hangs on a vanished port"
        # the vanished port is noticed as such, not waited out (that would be a timeout error)
        assert isinstance(outcome[0], PortGone) and str(link) in str(outcome[0])
        with pytest.raises(PortGone, match="cannot open"):
            probe.read()
    finally:
        first.kill()
    second = SimProbe(firmware, temperature=73.0, link=link)  # plugged in again
    try:
        assert probe.read().celsius == pytest.approx(73.0, abs=0.05)
    finally:
        probe.close()
        assert second.stop() == 0


def _raises(call: Callable[[], object]) -> BaseException | None:
    try:
        call()
    except BaseException as err:  # handed over to the test's thread
        return err
    return None


def test_implausible_jump_is_flagged(sim: SimProbe, probe: Probe) -> None:
    assert not probe.read().implausible
    sim.set_temperature(22.0)
    assert not probe.read().implausible  # within what a probe in a pot can do
    sim.set_temperature(150.0)
    jump = probe.read()
    assert jump.implausible and jump.jump_c == pytest.approx(128.0, abs=0.1)
    assert jump.celsius == pytest.approx(150.0, abs=0.05)  # flagged, not hidden


# ---- the CLI ---------------------------------------------------------------------------


@pytest.mark.usefixtures("ctrl_c_reaches_children")
def test_sensor_sim_and_read(firmware: Build, cache_home: Path) -> None:
    env = {**os.environ, "XDG_CACHE_HOME": str(cache_home)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "fondue_cli", "sensor", "sim", "--temperature", "73",
         "--fault", "open"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None and proc.stdin is not None
        port = _lines(proc.stdout, 1)[0].strip()
        assert Path(port).exists(), port
        result = _fondue("sensor", "read", "--port", port, env=env)
        assert result.returncode == 1 and "probe fault OPEN" in result.stderr
        proc.stdin.write("fault none\n")
        proc.stdin.flush()
        time.sleep(0.3)
        result = _fondue("sensor", "read", "--port", port, "--json", env=env)
        assert result.returncode == 0, result.stderr
        assert json.loads(result.stdout)["celsius"] == pytest.approx(73.0, abs=0.05)
    finally:
        stderr = _interrupt(proc)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr


@pytest.mark.usefixtures("ctrl_c_reaches_children")
def test_watch_prints_readings_until_interrupted(sim: SimProbe) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "fondue_cli", "sensor", "read", "--port", sim.port, "--watch",
         "--interval", "0.2", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    assert proc.stdout is not None
    try:
        lines = [json.loads(line) for line in _lines(proc.stdout, 3)]
    finally:
        _interrupt(proc)
    assert proc.returncode == 0
    assert [round(x["celsius"]) for x in lines] == [20, 20, 20]
    assert lines[0]["time"] < lines[1]["time"] < lines[2]["time"]


def test_another_device_on_the_port_is_named_garbled() -> None:
    """A device that is not the fondue firmware (here a GPS talking NMEA on a pty)."""
    master, slave = pty.openpty()
    tty.setraw(slave)

    def gps() -> None:
        try:
            while os.read(master, 64):
                os.write(master, b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9*47\r\n")
        except OSError:
            pass

    threading.Thread(target=gps, daemon=True).start()
    try:
        with pytest.raises(ProbeGarbled, match="garbled answer") as caught:
            Probe(os.ttyname(slave), boot_timeout=0.5).open()
        assert "fondue firmware (send ID)" in str(caught.value)
    finally:
        os.close(slave)
        os.close(master)


def test_missing_port_is_a_message_not_a_traceback(tmp_path: Path) -> None:
    result = _fondue("sensor", "read", "--port", str(tmp_path / "ttyUSB9"))
    assert result.returncode == 1
    assert "cannot open the probe's port" in result.stderr and "Traceback" not in result.stderr


def test_missing_toolchain_names_the_debian_packages(tmp_path: Path) -> None:
    env = {**os.environ, "PATH": str(tmp_path), "XDG_CACHE_HOME": str(tmp_path / "cache")}
    result = _fondue("sensor", "sim", env=env)
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    assert "avr-gcc (gcc-avr)" in result.stderr
    assert "apt-get install -y " + " ".join(DEBIAN_PACKAGES) in result.stderr


def test_build_is_cached(firmware: Build, cache_home: Path) -> None:
    stamp = firmware.elf.stat().st_mtime_ns
    again = build(FirmwareOptions(), cache_dir=cache_home / "fondue")
    assert again == firmware and again.elf.stat().st_mtime_ns == stamp
    assert firmware.elf.read_bytes()[:4] == b"\x7fELF"
