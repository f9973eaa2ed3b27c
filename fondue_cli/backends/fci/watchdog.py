"""Deadlines for pylibfranka calls, enforced from another process.

libfranka waits for a TCP reply without a deadline (``tcpBlockingReceiveResponse`` polls
forever), and the pylibfranka binding keeps the GIL while it waits: a robot that never answers
a command (a setter, the end of a motion, the Move reply after a mode change) hangs the whole
client, and no Python thread can run to notice. So the deadline lives in a small process of its
own (``python -m fondue_cli.backends.fci.watchdog``, standard library only):

* the client hands it a duplicate of each robot connection's TCP socket (``SCM_RIGHTS``) and,
  before every call that may block, writes a deadline into shared memory (one store: cheap
  enough for every 1 kHz cycle);
* when a deadline passes, the watchdog aborts that TCP connection (``connect(AF_UNSPEC)``: the
  kernel resets it and flags ECONNRESET); libfranka's wait then ends with
  ``NetworkException("libfranka: TCP connection got interrupted.")``, which the backend turns
  into a message naming the robot and the command that got no answer. The robot sees its
  connection reset and stops the motion; without commands it also stops by itself after
  20 lost packets;
* it also watches each connection's TCP state: when the robot closes its end (the kernel's
  CLOSE_WAIT), it notes when, so that the client can say "the robot closed the connection"
  even where libfranka only reports a UDP timeout a second later;
* if the client is still blocked ``grace`` seconds later (or had no socket to abort yet, e.g.
  inside the connection itself), the watchdog prints why and ends the client process: a
  hung process is worse than a stopped one, and the log writer (its own process) then closes
  the log as aborted.

The watchdog ends when the client closes its end of the socket pair (or dies).
"""

from __future__ import annotations

import ctypes
import mmap
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time

SLOTS = 16
#: per slot: deadline (CLOCK_MONOTONIC s, 0 = disarmed), tripped at (0 = not tripped),
#: peer closed at (0 = not seen: the robot closed its end of the connection)
_SLOT = struct.Struct("=ddd")
_SIZE = SLOTS * _SLOT.size


def _abort(fd: int) -> bool:
    """Reset the TCP connection behind ``fd`` (connect with AF_UNSPEC: Linux's disconnect)."""
    libc = ctypes.CDLL(None, use_errno=True)
    sa = struct.pack("=H14x", socket.AF_UNSPEC)
    return libc.connect(fd, sa, len(sa)) == 0


def robot_sockets(address_ip: str, port: int = 1337, pid: int | None = None) -> list[int]:
    """File descriptors of process ``pid`` (default: this one) that are TCP connections to
    ``address_ip:port`` (IPv4), from /proc."""
    base = f"/proc/{pid or 'self'}"
    inodes: dict[str, int] = {}
    try:
        entries = os.listdir(f"{base}/fd")
    except OSError:
        return []
    for fd in entries:
        try:
            link = os.readlink(f"{base}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes[link[8:-1]] = int(fd)
    try:
        packed = socket.inet_aton(address_ip)
    except OSError:
        return []
    want = f"{struct.unpack('<I', packed)[0]:08X}:{port:04X}"
    out = []
    try:
        lines = open(f"{base}/net/tcp").read().splitlines()[1:]
    except OSError:
        return []
    for line in lines:
        parts = line.split()
        if len(parts) > 9 and parts[2] == want and parts[9] in inodes:
            out.append(inodes[parts[9]])
    return sorted(out)


def tcp_state(fd: int) -> str | None:
    """The kernel's TCP state of this process's socket ``fd`` (``ESTABLISHED``, ``CLOSE_WAIT``:
    the peer closed, ``FIN_WAIT1``/``FIN_WAIT2``: this side closed first, ...), or None."""
    names = {1: "ESTABLISHED", 2: "SYN_SENT", 3: "SYN_RECV", 4: "FIN_WAIT1", 5: "FIN_WAIT2",
             6: "TIME_WAIT", 7: "CLOSE", 8: "CLOSE_WAIT", 9: "LAST_ACK", 10: "LISTEN", 11: "CLOSING"}
    try:
        link = os.readlink(f"/proc/self/fd/{fd}")
        inode = link[8:-1] if link.startswith("socket:[") else None
        if inode is None:
            return None
        for line in open("/proc/self/net/tcp").read().splitlines()[1:]:
            parts = line.split()
            if len(parts) > 9 and parts[9] == inode:
                return names.get(int(parts[3], 16), parts[3])
    except OSError:
        return None
    return None


class Watchdog:
    """The client's handle on the watchdog process (see the module docstring)."""

    def __init__(self, grace: float = 5.0) -> None:
        self.grace = float(grace)
        self._memfd = os.memfd_create("fondue-watchdog")
        os.ftruncate(self._memfd, _SIZE)
        self._mem = mmap.mmap(self._memfd, _SIZE)
        self._sock, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._proc: subprocess.Popen | None = subprocess.Popen(
            [sys.executable, "-m", "fondue_cli.backends.fci.watchdog", str(self._memfd),
             str(child.fileno()), str(os.getpid()), repr(self.grace)],
            pass_fds=(self._memfd, child.fileno()), stdin=subprocess.DEVNULL)
        child.close()
        self._used = 0

    def slot(self, label: str) -> int:
        """A new slot for one connection; ``label`` names it in the watchdog's own message."""
        i = self._used
        if i >= SLOTS:
            raise RuntimeError("too many watchdog slots")
        self._used += 1
        self._send(f"label {i} {label}".encode())
        return i

    def register(self, slot: int, fd: int) -> None:
        """Give the watchdog a duplicate of the TCP socket ``fd`` to abort for ``slot``."""
        socket.send_fds(self._sock, [f"fd {slot}".encode()], [fd])

    def _send(self, msg: bytes) -> None:
        try:
            self._sock.send(msg[:4096])
        except OSError:
            pass

    def arm(self, slot: int, seconds: float) -> None:
        """Deadline ``seconds`` from now for the call about to start on ``slot``."""
        struct.pack_into("=dd", self._mem, slot * _SLOT.size, time.monotonic() + seconds, 0.0)

    def disarm(self, slot: int) -> None:
        struct.pack_into("=d", self._mem, slot * _SLOT.size, 0.0)

    def tripped(self, slot: int) -> bool:
        """Whether the watchdog aborted ``slot``'s connection (since the last :meth:`arm`)."""
        return _SLOT.unpack_from(self._mem, slot * _SLOT.size)[1] > 0.0

    def peer_closed(self, slot: int) -> bool:
        """Whether the watchdog saw the robot close ``slot``'s connection."""
        return _SLOT.unpack_from(self._mem, slot * _SLOT.size)[2] > 0.0

    def close(self) -> None:
        if self._proc is None:
            return
        try:
            self._sock.close()
        except OSError:
            pass
        try:
            self._proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._proc = None
        self._mem.close()
        os.close(self._memfd)

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def _main(argv: list[str]) -> int:
    memfd, sockfd, parent, grace = int(argv[0]), int(argv[1]), int(argv[2]), float(argv[3])
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the client's to handle
    mem = mmap.mmap(memfd, _SIZE)
    sock = socket.socket(fileno=sockfd)
    fds: dict[int, int] = {}
    labels: dict[int, str] = {}
    last_state_check = 0.0
    while True:
        r, _, _ = select.select([sock], [], [], 0.01)
        if r:
            try:
                msg, got, _, _ = socket.recv_fds(sock, 4096, 4)
            except OSError:
                return 0
            if not msg and not got:
                return 0  # the client closed its end or died
            words = msg.decode(errors="replace").split(" ", 2)
            if got:
                fds[int(words[1])] = got[0]
                for extra in got[1:]:
                    os.close(extra)
            elif words[0] == "label" and len(words) == 3:
                labels[int(words[1])] = words[2]
        now = time.monotonic()
        if fds and now - last_state_check > 0.02:
            last_state_check = now
            for slot, fd in fds.items():
                off = slot * _SLOT.size
                if _SLOT.unpack_from(mem, off)[2] == 0.0 and tcp_state(fd) == "CLOSE_WAIT":
                    struct.pack_into("=d", mem, off + 16, now)
        for slot in range(SLOTS):
            deadline, tripped, _ = _SLOT.unpack_from(mem, slot * _SLOT.size)
            if deadline <= 0.0 or now < deadline:
                continue
            if tripped == 0.0:
                struct.pack_into("=dd", mem, slot * _SLOT.size, deadline, now)  # first: the client wakes at once
                if slot in fds:
                    _abort(fds[slot])
            elif now > tripped + (grace if slot in fds else 0.5):
                what = labels.get(slot, f"connection {slot}")
                sys.stderr.write(
                    f"fondue: {what}: the robot client stayed blocked {now - deadline + 0.0:.1f} s past "
                    "its deadline; ending the process (a robot that gets no commands stops by itself)\n")
                sys.stderr.flush()
                try:
                    os.kill(parent, signal.SIGKILL)
                except OSError:
                    pass
                return 1


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
