"""The simulated probe: the real firmware on a simulated Nano, behind a pseudo-terminal.

:func:`build` compiles the firmware (fondue_cli/sensors/firmware, which the checkout also
shows as hardware/temp_sensor; avr-gcc and Debian's Arduino core) and the firmware-in-the-loop
harness (its sim/, against libsimavr) into a cache directory keyed by their sources and build
options, so that it happens once. The sources are package data: an installed wheel reads
them where it is installed and writes nothing there.
:class:`SimProbe` starts the harness: the ELF runs on a simulated ATmega328P at 16 MHz,
its UART is a pty that :class:`~fondue_cli.sensors.probe.Probe` opens like a real port,
and a MAX31865 and PT1000 stand in on its SPI bus. Commands on the harness's stdin set the
temperature and inject faults; the harness exits with status 3 if the firmware breaks the
MAX31865's datasheet. The harness links libsimavr (GPL-3): it stays a separate program
that fondue only talks to through the pty and pipes.
"""

from __future__ import annotations

import collections
import fcntl
import hashlib
import os
import queue
import shutil
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from fondue_cli.errors import Diagnostic, FondueError

DEBIAN_PACKAGES = (
    "gcc-avr", "avr-libc", "binutils-avr", "arduino-core-avr",   # the firmware
    "libsimavr-dev", "libelf-dev", "pkg-config", "gcc", "make",  # the harness
)
ARDUINO_AVR = Path("/usr/share/arduino/hardware/arduino/avr")
AVR_LIBC_IO = Path("/usr/lib/avr/include/avr/io.h")
FAULTS = ("open", "short", "nochip")


class ToolchainMissing(FondueError):
    """The tools to build the firmware or the harness are not installed."""

    def __init__(self, missing: list[str]):
        self.missing = missing
        super().__init__(
            [Diagnostic(
                "cannot build the simulated probe: missing " + ", ".join(missing),
                hint="sudo apt-get install -y " + " ".join(DEBIAN_PACKAGES))],
            exit_code=1)


class SimError(FondueError):
    """The simulated probe could not be built or started, or stopped on its own."""

    def __init__(self, message: str, hint: str | None = None):
        super().__init__([Diagnostic(message, hint=hint)], exit_code=1)


@dataclass(frozen=True)
class FirmwareOptions:
    """Build options of the firmware (see hardware/temp_sensor/temp_sensor.ino)."""

    wires: int = 2
    filter_hz: int = 50
    rref_ohm: int = 4300
    r0_ohm: int = 1000
    temp_min_c: int = -100
    temp_max_c: int = 300

    def make_args(self) -> list[str]:
        return [f"RTD_WIRES={self.wires}", f"FILTER_HZ={self.filter_hz}",
                f"RREF_OHM={self.rref_ohm}", f"R0_OHM={self.r0_ohm}",
                f"TEMP_MIN_C={self.temp_min_c}", f"TEMP_MAX_C={self.temp_max_c}"]


@dataclass(frozen=True)
class Build:
    """A built firmware ELF and harness program."""

    elf: Path
    harness: Path
    options: FirmwareOptions


def hardware_dir() -> Path:
    """The firmware's sources: the package's ``sensors/firmware`` (or $FONDUE_HARDWARE_DIR).

    Only read: every build output goes to :func:`cache_root` (``make BUILD=...``).
    """
    env = os.environ.get("FONDUE_HARDWARE_DIR")
    path = Path(env) if env else Path(__file__).resolve().parent / "firmware"
    if not (path / "temp_sensor.ino").is_file():
        raise SimError(
            f"the probe firmware sources are not at {path}",
            "reinstall fondue-cli (its wheel carries them), or set FONDUE_HARDWARE_DIR to a "
            "copy of hardware/temp_sensor")
    return path


def cache_root() -> Path:
    """$XDG_CACHE_HOME/fondue, else ~/.cache/fondue."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fondue"


def missing_toolchain() -> list[str]:
    """What is missing to build the firmware and the harness, each with its Debian package."""
    missing = []
    for tool, package in (("make", "make"), ("cc", "gcc"), ("pkg-config", "pkg-config"),
                          ("avr-gcc", "gcc-avr"), ("avr-g++", "gcc-avr"),
                          ("avr-objcopy", "binutils-avr")):
        if shutil.which(tool) is None:
            missing.append(f"{tool} ({package})")
    if not AVR_LIBC_IO.is_file():
        missing.append(f"{AVR_LIBC_IO} (avr-libc)")
    if not (ARDUINO_AVR / "cores" / "arduino" / "Arduino.h").is_file():
        missing.append(f"the Arduino AVR core in {ARDUINO_AVR} (arduino-core-avr)")
    if shutil.which("pkg-config") is not None:
        for module, package in (("simavr", "libsimavr-dev"), ("libelf", "libelf-dev")):
            if subprocess.run(["pkg-config", "--exists", module]).returncode != 0:
                missing.append(f"{module} for pkg-config ({package})")
    return missing


def _source_key(src: Path, options: FirmwareOptions) -> str:
    digest = hashlib.sha256(repr(options).encode())
    for name in ("temp_sensor.ino", "Makefile", "sim/simprobe.c", "sim/Makefile"):
        digest.update(name.encode() + b"\0" + (src / name).read_bytes())
    return digest.hexdigest()[:16]


def build(options: FirmwareOptions = FirmwareOptions(), cache_dir: Path | None = None) -> Build:
    """The firmware ELF and the harness for ``options``, built on first use and cached.

    They go to ``cache_dir`` (default :func:`cache_root`) under a key of their sources and
    options, so an edited source is rebuilt. Raises :class:`ToolchainMissing` (naming the
    Debian packages) when they must be built and cannot be.
    """
    src = hardware_dir()
    out = (cache_dir or cache_root()) / "temp_sensor" / _source_key(src, options)
    result = Build(out / "temp_sensor.elf", out / "fondue-simprobe", options)
    if result.elf.is_file() and result.harness.is_file():
        return result
    missing = missing_toolchain()
    if missing:
        raise ToolchainMissing(missing)
    out.mkdir(parents=True, exist_ok=True)
    with open(out.parent / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another fondue may be building the same thing
        if result.elf.is_file() and result.harness.is_file():
            return result
        jobs = f"-j{os.cpu_count() or 1}"
        _make(["make", "-C", str(src), jobs, f"BUILD={out / 'fw'}", *options.make_args()])
        _make(["make", "-C", str(src / "sim"), f"BUILD={out / 'sim'}"])
        # renamed last, so that a build cut short never looks finished
        os.replace(out / "sim" / "fondue-simprobe", result.harness)
        os.replace(out / "fw" / "temp_sensor.elf", result.elf)
    return result


def _make(command: list[str]) -> None:
    proc = subprocess.run(command, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
        raise SimError(f"building the simulated probe failed: {' '.join(command)}\n{tail}",
                       "the packages are: " + " ".join(DEBIAN_PACKAGES))


class SimProbe:
    """A running harness: the firmware on a simulated Nano, its UART on the pty :attr:`port`.

    ``realtime`` paces the simulation to the wall clock (otherwise it runs as fast as it
    can, about 3x); ``link`` also makes that path a symlink to the pty, so that a
    restarted simulator can come back on the same port name. ``probe_wires`` is how the
    simulated PT1000 is wired (default: as the firmware was built).
    """

    def __init__(self, build: Build, *, temperature: float = 20.0, fault: str | None = None,
                 realtime: bool = False, link: str | os.PathLike[str] | None = None,
                 boot_delay_ms: int = 50, probe_wires: int | None = None):
        if fault is not None and fault not in FAULTS:
            raise ValueError(f"fault must be one of {FAULTS}, not {fault!r}")
        if not -200.0 <= float(temperature) <= 850.0:  # also NaN, which the harness's atof takes
            raise SimError(f"the simulated PT1000's temperature must be within -200 .. 850 °C "
                           f"(IEC 60751), not {temperature!r}")
        args = [str(build.harness), "--temperature", repr(float(temperature)),
                "--rref", str(build.options.rref_ohm), "--r0", str(build.options.r0_ohm),
                "--wires", str(probe_wires or build.options.wires),
                "--boot-delay-ms", str(boot_delay_ms)]
        if fault:
            args += ["--fault", fault]
        if realtime:
            args.append("--realtime")
        if link is not None:
            args += ["--link", os.fspath(link)]
        self.port = ""
        self.violations: list[str] = []
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._stderr: collections.deque[str] = collections.deque(maxlen=40)
        self._command_lock = threading.Lock()
        self._paused_s = 0.0                  # wall seconds spent paused, before this pause
        self._paused_since: float | None = None
        self._proc = subprocess.Popen(
            [*args, str(build.elf)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, bufsize=1, start_new_session=True)
        threading.Thread(target=self._pump_stdout, daemon=True).start()
        threading.Thread(target=self._pump_stderr, daemon=True).start()
        first = self._next_line(10.0)
        if not first.startswith("PTY "):
            self.kill()
            raise SimError(f"the simulated probe did not start: {first}", self.stderr_tail())
        self.port = os.fspath(link) if link is not None else first[4:].strip()

    # ---- control ---------------------------------------------------------------------

    def command(self, line: str, timeout: float = 5.0) -> str:
        """Send one harness command; returns its ``OK ...`` acknowledgement."""
        with self._command_lock:
            try:
                assert self._proc.stdin is not None
                self._proc.stdin.write(line + "\n")
                self._proc.stdin.flush()
            except (BrokenPipeError, ValueError):
                raise self._died() from None
            answer = self._next_line(timeout)
            if not answer.startswith("OK"):
                raise SimError(f"the simulated probe refused {line!r}: {answer}")
            return answer

    def set_temperature(self, celsius: float) -> None:
        self.command(f"temp {celsius!r}")

    def set_fault(self, fault: str | None) -> None:
        """Inject ``open``, ``short`` or ``nochip``; None removes it."""
        if fault is not None and fault not in FAULTS:
            raise ValueError(f"fault must be one of {FAULTS}, not {fault!r}")
        self.command(f"fault {fault or 'none'}")

    def pause(self) -> None:
        """Stop the simulated MCU (the pty stays open): a Nano that hangs."""
        self.command("pause")
        if self._paused_since is None:
            self._paused_since = time.monotonic()

    def resume(self) -> None:
        self.command("resume")
        if self._paused_since is not None:
            self._paused_s += time.monotonic() - self._paused_since
            self._paused_since = None

    def clock(self) -> float:
        """The simulated Nano's time in seconds, for :class:`~fondue_cli.sensors.probe.Probe`'s
        timeouts: t = cycles / 16 MHz (the harness's ``status``; 0 until the MCU starts, 50 ms
        of wall time after the port is first opened) + the wall time it was paused.

        The simulation runs about 3x faster than real time on an idle machine and slower
        than it on a loaded one; a driver timing out on this clock waits for what the
        firmware could do in that time, not for what the machine did. A paused Nano is
        hung, and a hung Nano's time passes as its host's does: so the pauses count in
        wall time, and a driver still times out against it. A harness that stops answering
        raises :class:`SimError` within 5 s (:meth:`command`), so a driver never waits on a
        clock that stands still.
        """
        t = float(self.status()["t"])
        since = self._paused_since
        return t + self._paused_s + (time.monotonic() - since if since is not None else 0.0)

    def status(self) -> dict[str, str]:
        """The harness's counters, e.g. ``conversions`` (1-shot conversions so far)."""
        words = self.command("status").split()[2:]
        return dict(word.split("=", 1) for word in words)

    # ---- lifetime --------------------------------------------------------------------

    @property
    def pid(self) -> int:
        """The harness's process id (its own session: signals reach it alone)."""
        return self._proc.pid

    @property
    def returncode(self) -> int | None:
        return self._proc.poll()

    def wait(self, timeout: float | None = None) -> int:
        return self._proc.wait(timeout)

    def stop(self, timeout: float = 5.0) -> int:
        """End the harness (``quit``); returns its exit status (3 = protocol violation)."""
        if self._proc.poll() is None:
            try:
                assert self._proc.stdin is not None
                self._proc.stdin.close()  # end of stdin ends the harness
            except (BrokenPipeError, OSError):
                pass
            try:
                self._proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        return self._proc.wait()

    def kill(self) -> None:
        """SIGKILL: the port vanishes at once, as when a USB cable is pulled."""
        if self._proc.poll() is None:
            self._proc.send_signal(signal.SIGKILL)
        self._proc.wait()

    def stderr_tail(self) -> str:
        return "\n".join(self._stderr)

    def __enter__(self) -> SimProbe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- pipes -------------------------------------------------------------------------

    def _pump_stdout(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            line = line.rstrip("\n")
            if line.startswith(("VIOLATION", "CRASHED")):
                self.violations.append(line)
            self._lines.put(line)
        self._lines.put(None)

    def _pump_stderr(self) -> None:
        assert self._proc.stderr is not None
        for line in self._proc.stderr:
            self._stderr.append(line.rstrip("\n"))

    def _next_line(self, timeout: float) -> str:
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            raise SimError(f"the simulated probe did not answer within {timeout:.0f} s") from None
        if line is None:
            self._lines.put(None)  # stays at the end for the next caller
            raise self._died()
        return line

    def _died(self) -> SimError:
        try:
            code: int | str = self._proc.wait(5.0)
        except subprocess.TimeoutExpired:
            code = "unknown (still running)"
        last = self.violations[-1] if self.violations else f"exit status {code}"
        return SimError(f"the simulated probe stopped: {last}", self.stderr_tail() or None)
