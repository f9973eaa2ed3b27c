"""Serial driver for the fondue PT1000 probe (thesis 4.2.1 and 4.2.3, fig. 4.20).

The probe is an Arduino Nano reading a MAX31865 RTD converter; it answers one command per
line on its USB serial port at 115200 baud. hardware/temp_sensor/PROTOCOL.md is the
contract. :class:`Probe` opens the port, checks it talks to the fondue firmware (``ID``),
and reads one temperature at a time with a timeout and retries. One request is in flight
at a time (a lock per probe, and the port is opened exclusively). Every answer is checked:
its code, resistance and temperature must agree by IEC 60751 (:mod:`fondue_cli.sensors.rtd`),
so a garbled digit is caught, not believed. A reading that moves more than physics allows
since the last plausible one is flagged (:attr:`Reading.implausible`).

Errors are :class:`ProbeError` subclasses (all :class:`~fondue_cli.errors.FondueError`, so
the CLI prints them without a traceback) whose hints say what to check.
"""

from __future__ import annotations

import errno
import os
import re
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import serial

from fondue_cli.errors import Diagnostic, FondueError
from fondue_cli.sensors import rtd

BAUDRATE = 115200
FIRMWARE_NAME = "fondue-temp"
LINE_LIMIT = 256  # no answer of the firmware is longer; more means noise or another device


class ProbeError(FondueError):
    """Something between the controller and the PT1000 went wrong; ``port`` says where."""

    def __init__(self, message: str, hint: str | None = None, port: str | None = None):
        super().__init__([Diagnostic(message, hint=hint)], exit_code=1)
        self.port = port
        self.message = message
        self.hint = hint


class ProbeTimeout(ProbeError):
    """The probe did not answer within the timeout."""


class ProbeGarbled(ProbeError):
    """An answer that is not what the protocol allows (noise, wrong baud, another device)."""

    def __init__(self, message: str, hint: str | None = None, port: str | None = None,
                 line: str = ""):
        super().__init__(message, hint, port)
        self.line = line


class PortGone(ProbeError):
    """The serial port cannot be opened, or vanished while in use (cable pulled)."""


class ProbeFault(ProbeError):
    """The firmware answered with a probe fault instead of a temperature.

    ``fault`` is the firmware's name for it (OPEN, SHORT, HIGH, LOW, OVUV, WIRING, NOCHIP,
    UNKNOWN) and ``status`` the MAX31865 fault status register (None for NOCHIP).
    """

    def __init__(self, message: str, hint: str | None, port: str, fault: str,
                 status: int | None):
        super().__init__(message, hint, port)
        self.fault = fault
        self.status = status


FAULT_HINTS = {
    "OPEN": "the PT1000 circuit is open: check that the probe is plugged into the MAX31865 "
            "board and that no wire of its cable is broken",
    "SHORT": "the PT1000 is shorted: check the probe cable for a crushed spot and its "
             "connector for water",
    "HIGH": "the reading is above the firmware's window of {min_c:g} .. {max_c:g} °C: a "
            "hotter pot than the probe is built for, a wrong R_ref, or a bad contact",
    "LOW": "the reading is below the firmware's window of {min_c:g} .. {max_c:g} °C: a "
           "PT100 instead of a PT1000, a wrong R_ref, or a partial short",
    "OVUV": "over- or under-voltage on a MAX31865 input: check the board's 3.3/5 V supply "
            "and that no probe wire touches anything else",
    "WIRING": "FORCE- is open: check the 2/3/4-wire jumpers on the MAX31865 board and the "
              "probe wires on its F- and RTD- terminals",
    "NOCHIP": "the MAX31865 does not answer on SPI: check its wires to the Nano (D10 CS, "
              "D11 SDI, D12 SDO, D13 CLK, 5V, GND)",
    "UNKNOWN": "the converter flagged a fault it did not explain: send CLEAR and read again",
}


@dataclass(frozen=True)
class Identity:
    """What the firmware says about itself (``ID``)."""

    name: str
    version: str
    rref: float
    r0: float
    wires: int
    filter_hz: int
    min_c: float
    max_c: float
    chip_ok: bool


@dataclass(frozen=True)
class Reading:
    """One temperature from the probe.

    ``time`` is when the answer arrived (seconds since the epoch); ``jump_c`` is the change
    since the previous plausible reading, and ``implausible`` says it is more than the
    probe's limits allow in the time between them.
    """

    celsius: float
    resistance_ohm: float
    code: int
    time: float
    port: str
    implausible: bool = False
    jump_c: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


_GET = re.compile(r"OK GET t=(-?\d+\.\d+) r=(\d+\.\d+) code=(\d+)")
_FAULT = re.compile(r"ERR GET FAULT ([A-Z]+) status=0x([0-9A-F]{2})")
_ID = re.compile(
    r"OK ID (\S+) (\S+) rref=(\S+) r0=(\S+) wires=(\d) filter=(\d+) min=(\S+) max=(\S+)"
    r" chip=(ok|missing)"
)


class Probe:
    """The fondue PT1000 probe on a serial port.

    ``timeout`` bounds each request (a conversion takes 80 ms), ``retries`` is how many
    times a timed-out or garbled request is sent again, and ``boot_timeout`` how long to
    wait for the firmware after opening the port (a Nano restarts when its port opens).
    A reading more than ``max_step_c + max_rate_c_per_s * dt`` away from the previous
    plausible one is flagged: a stainless PT1000 in a fondue cannot move faster.

    ``clock`` is what ``timeout`` and ``boot_timeout`` are measured on, in seconds: the
    wall clock (:func:`time.monotonic`) for a real Nano; a simulated one passes its own
    clock (:meth:`fondue_cli.sensors.simprobe.SimProbe.clock`, the simulated CPU's cycles
    / 16 MHz), so that a deadline t_0 + T means T seconds of the firmware's time however
    slowly a loaded machine simulates it, and a firmware that does not answer is still
    timed out after T of its own seconds.
    """

    def __init__(self, port: str, *, timeout: float = 1.0, retries: int = 2,
                 boot_timeout: float = 3.0, max_step_c: float = 5.0,
                 max_rate_c_per_s: float = 10.0, clock: Callable[[], float] = time.monotonic):
        self.port = port
        self.clock = clock
        self.timeout = timeout
        self.retries = retries
        self.boot_timeout = boot_timeout
        self.max_step_c = max_step_c
        self.max_rate_c_per_s = max_rate_c_per_s
        self.identity: Identity | None = None
        self._serial: serial.Serial | None = None
        self._lock = threading.Lock()
        self._pending = bytearray()
        self._last_plausible: Reading | None = None

    # ---- public ----------------------------------------------------------------------

    def open(self) -> Identity:
        """Open the port and check that the fondue firmware answers ``ID``."""
        with self._lock:
            self._ensure_open()
            assert self.identity is not None
            return self.identity

    def close(self) -> None:
        with self._lock:
            self._drop()

    def __enter__(self) -> Probe:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self) -> Reading:
        """One temperature: sends ``GET``, retries on timeouts, garbage and a lost port.

        A probe fault raises :class:`ProbeFault` (and clears the converter's latched fault,
        so the next read tells whether it is still there).
        """
        with self._lock:
            line = self._transact("GET")
            if line.startswith("ERR"):
                raise self._fault(line)
            reading = self._parse_reading(line)
            last = self._last_plausible
            if last is not None:
                jump = reading.celsius - last.celsius
                elapsed = max(0.0, reading.time - last.time)
                allowed = self.max_step_c + self.max_rate_c_per_s * elapsed
                reading = Reading(**{**reading.as_dict(), "jump_c": round(jump, 3),
                                     "implausible": abs(jump) > allowed})
            if not reading.implausible:
                self._last_plausible = reading
            return reading

    def clear(self) -> None:
        """Clear the MAX31865's latched fault status (``CLEAR``)."""
        with self._lock:
            line = self._transact("CLEAR")
            if line != "OK CLEAR":
                raise self._fault(line)

    def identify(self) -> Identity:
        """Ask the firmware again who it is (``ID``)."""
        with self._lock:
            self.identity = self._parse_identity(self._transact("ID"))
            return self.identity

    # ---- one request -----------------------------------------------------------------

    def _transact(self, command: str) -> str:
        """Send ``command`` until it is answered; returns the answer line.

        Retries are for a probe that answered before: a port that stays silent for the whole
        ``boot_timeout`` after opening has no fondue firmware behind it (or none running), and
        opening it again would only wait as long again (three times 3 s it was) — that
        timeout is raised at once, saying it was the wait for the firmware after opening.
        """
        error: ProbeError | None = None
        for _ in range(1 + self.retries):
            try:
                self._ensure_open()
            except PortGone as err:
                self._drop()
                error = err
                time.sleep(0.05)
                continue
            try:
                return self._exchange(command, self.timeout)
            except PortGone as err:
                self._drop()
                error = err
                time.sleep(0.05)
            except (ProbeTimeout, ProbeGarbled) as err:
                error = err
        assert error is not None
        raise error

    def _exchange(self, command: str, timeout: float, flush: bool = True) -> str:
        """Write one request line and wait for the line that answers it.

        ``flush`` first drops what the port has received (answers to requests that timed
        out); the boot wait's repeated ``ID`` keeps it, so that a late answer to the previous
        ``ID`` still counts. A line that arrived by the deadline counts however late this
        process gets to read it (:meth:`_read_line`).
        """
        ser = self._serial
        assert ser is not None
        try:
            if flush:
                ser.reset_input_buffer()
                self._pending.clear()
            ser.write(command.encode("ascii") + b"\n")
        except serial.SerialTimeoutException:
            raise self._timeout(command, timeout) from None
        except (serial.SerialException, OSError) as err:
            raise self._gone(err) from None
        deadline = self.clock() + timeout
        late = False
        while True:
            line = self._read_line(deadline, late)
            if line is None:
                raise self._timeout(command, timeout)
            words = line.split()
            if words and not line.startswith("#"):
                if words[0] in ("OK", "ERR") and len(words) >= 2 and words[1] == command:
                    return line
                if words[:2] == ["ERR", "LINE"]:
                    raise ProbeGarbled(
                        f"the probe on {self.port} did not understand {command!r}: {line}",
                        "line noise or another program writing to the port; it is retried",
                        self.port, line)
                if words[0] not in ("OK", "ERR"):
                    raise self._garbled(line)
            # the boot banner, an empty line, or an answer to an earlier request that timed
            # out: skipped; past the deadline only the lines already received are looked at
            # (a device that talks without end is still timed out)
            late = late or self.clock() >= deadline

    def _read_line(self, deadline: float, late: bool = False) -> str | None:
        """The next whole line, or None if none had arrived when :attr:`clock` reached
        ``deadline`` (``late``: it has already).

        The clock is read before the port: whatever the probe sent before that moment is in
        the port's buffer then, and is still read. So a process that the machine leaves
        waiting for the CPU past the deadline does not call an answer that came in time a
        timeout.
        """
        while b"\n" not in self._pending:
            if late or self.clock() >= deadline:
                self._receive(wait=False)
                if b"\n" not in self._pending:
                    return None
                break
            self._receive(wait=True)
        raw, _, rest = self._pending.partition(b"\n")
        self._pending = bytearray(rest)
        try:
            text = raw.decode("ascii").strip("\r")
        except UnicodeDecodeError:
            raise self._garbled(repr(bytes(raw[:60]))) from None
        if not text.isprintable():
            raise self._garbled(repr(text[:60]))
        return text

    def _receive(self, wait: bool) -> None:
        """Add what the port has received to the pending bytes; ``wait``: up to the port's
        read timeout (50 ms) for at least one byte, else only what is there."""
        ser = self._serial
        assert ser is not None
        try:
            waiting = ser.in_waiting
            chunk = ser.read(max(1, waiting)) if wait else ser.read(waiting) if waiting else b""
        except (serial.SerialException, OSError) as err:
            raise self._gone(err) from None
        self._pending += chunk
        if len(self._pending) > LINE_LIMIT and b"\n" not in self._pending:
            head = bytes(self._pending[:60])
            self._pending.clear()
            raise self._garbled(repr(head))

    # ---- the port --------------------------------------------------------------------

    def _ensure_open(self) -> None:
        """Open the port if it is not, and wait for the firmware to answer ``ID``."""
        if self._serial is not None:
            return
        try:
            self._serial = serial.Serial(self.port, BAUDRATE, timeout=0.05, write_timeout=1.0,
                                         exclusive=True)
        except (serial.SerialException, OSError) as err:
            raise self._cannot_open(err) from None
        self._pending.clear()
        try:
            self._serial.write(b"\n")  # ends any half line left from before
        except (serial.SerialException, OSError) as err:
            self._drop()
            raise self._gone(err) from None
        deadline = self.clock() + self.boot_timeout
        flush = True
        while True:  # ID until the firmware has booted and answers
            try:
                line = self._exchange("ID", min(0.5, max(0.05, deadline - self.clock())), flush)
                self.identity = self._parse_identity(line)
                return
            except (ProbeTimeout, ProbeGarbled) as err:
                flush = isinstance(err, ProbeGarbled)  # a late answer to this ID still counts
                if self.clock() >= deadline:
                    self._drop()
                    if isinstance(err, ProbeGarbled):
                        raise
                    raise self._boot_timeout() from None
            except ProbeError:
                self._drop()
                raise

    def _drop(self) -> None:
        if self._serial is not None:
            try:
                self._serial.close()
            except (serial.SerialException, OSError):
                pass
        self._serial = None
        self._pending.clear()

    # ---- parsing -------------------------------------------------------------------------

    def _parse_identity(self, line: str) -> Identity:
        m = _ID.fullmatch(line)
        if not m or m[1] != FIRMWARE_NAME:
            raise ProbeGarbled(
                f"{self.port} answers ID with {line!r}, not the fondue firmware",
                "flash hardware/temp_sensor onto the Nano (make -C hardware/temp_sensor upload)",
                self.port, line)
        return Identity(m[1], m[2], float(m[3]), float(m[4]), int(m[5]), int(m[6]),
                        float(m[7]), float(m[8]), m[9] == "ok")

    def _parse_reading(self, line: str) -> Reading:
        m = _GET.fullmatch(line)
        if not m:
            raise self._garbled(line)
        celsius, ohm, code = float(m[1]), float(m[2]), int(m[3])
        ident = self.identity
        assert ident is not None
        try:
            expect_ohm = rtd.resistance_from_code(code, ident.rref)
            expect_c = rtd.celsius_from_resistance(expect_ohm, ident.r0)
        except ValueError:
            raise self._garbled(line) from None
        if abs(expect_ohm - ohm) > 0.01 or abs(expect_c - celsius) > 0.01:
            raise ProbeGarbled(
                f"inconsistent answer from {self.port}: {line!r}; code {code} is "
                f"{expect_ohm:.3f} ohm and {expect_c:.3f} degC by IEC 60751",
                "line noise, or a firmware built with another R_ref/R0 than its ID says",
                self.port, line)
        return Reading(celsius, ohm, code, time.time(), self.port)

    def _fault(self, line: str) -> ProbeError:
        m = _FAULT.fullmatch(line)
        if m:
            fault, status = m[1], int(m[2], 16)
        elif line.split()[2:3] == ["NOCHIP"]:
            fault, status = "NOCHIP", None
        else:
            return self._garbled(line)
        if fault != "NOCHIP":
            try:  # the status is latched: clear it so the next read tells the truth
                self._exchange("CLEAR", self.timeout)
            except ProbeError:
                pass
        where = f" (fault status 0x{status:02X})" if status is not None else ""
        ident = self.identity
        hint = FAULT_HINTS.get(fault, FAULT_HINTS["UNKNOWN"]).format(
            min_c=ident.min_c if ident else float("nan"),
            max_c=ident.max_c if ident else float("nan"))
        return ProbeFault(f"probe fault {fault} on {self.port}{where}", hint, self.port,
                          fault, status)

    # ---- errors that say what to check -------------------------------------------------

    def _timeout(self, command: str, timeout: float) -> ProbeTimeout:
        return ProbeTimeout(
            f"no answer to {command} from the probe on {self.port} within {timeout:.1f} s",
            "is the Nano plugged in and running the fondue firmware (send ID at 115200 baud)?",
            self.port)

    def _boot_timeout(self) -> ProbeTimeout:
        return ProbeTimeout(
            f"no answer to ID from the probe on {self.port} within {self.boot_timeout:.1f} s of "
            "opening the port (the fondue firmware answers about 2 s after the Nano restarts)",
            "is this the Nano's port, and does it run the fondue firmware? `ls /dev/serial/by-id/` "
            "lists the ports; `fondue sensor sim` starts a simulated probe",
            self.port)

    def _garbled(self, text: str) -> ProbeGarbled:
        return ProbeGarbled(
            f"garbled answer from the probe on {self.port}: {text}",
            "is the port at 115200 baud, and is it the fondue firmware (send ID)?",
            self.port, text)

    def _gone(self, err: BaseException) -> PortGone:
        return PortGone(
            f"the probe's port {self.port} went away ({err})",
            "is the USB cable still plugged in? The driver reopens the port on the next read",
            self.port)

    def _cannot_open(self, err: BaseException) -> PortGone:
        code = getattr(err, "errno", None)
        text = str(err)
        reason = os.strerror(code) if isinstance(code, int) else text
        if code == errno.EACCES:
            hint = ("add yourself to the dialout group (sudo usermod -aG dialout $USER) and "
                    "log in again")
        elif "lock" in text or code == errno.EBUSY:
            reason = "another program is using it"
            hint = "is another `fondue sensor read --watch` (or a serial terminal) running?"
        else:
            hint = ("is the Nano plugged in? Its port is listed by `ls /dev/serial/by-id/`; "
                    "`fondue sensor sim` starts a simulated probe")
        return PortGone(f"cannot open the probe's port {self.port}: {reason}", hint, self.port)
