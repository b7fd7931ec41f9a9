"""The guardian: a tiny process that stops the chair when the bridge dies or hangs.

``jaxwheel-bridge`` spawns it at start-up (``python -m jaxwheel.bridge.guardian``; it imports
only the standard library, pyserial and the protocol's frame builders, no JAX: it is ready in
~0.1 s). They share one pipe: the bridge holds the write end, the guardian the read end.

- Every control tick the bridge writes ``h`` (heartbeat). Once the first one came, no heartbeat
  for ``guardian.heartbeat_timeout_s`` means a hung bridge: the guardian stops and releases the
  chair, then sends the bridge SIGTERM (its own stop path).
- The bridge dying in any way (SIGKILL, a crash, the OOM killer) closes its end: the guardian
  reads EOF and stops and releases the chair. The kernel closes a killed process's files only
  after tearing down its memory (~0.4 GB for the bridge: on EOF alone the guardian acted
  42-529 ms after ``kill -9`` on the loaded development VM), so a heartbeat
  ``guardian.dying_check_s`` late already makes the guardian look at ``/proc/<pid>/stat``: a
  process that is exiting (PF_EXITING, zombie, or gone) is dead for this purpose, and the chair
  is stopped at once.
- After a clean shutdown (zero velocity and host control released by the bridge itself) the
  bridge writes ``q``: the guardian then exits on EOF without writing (the rider may already be
  driving with the joystick; a zero with the host flag would take the chair from them).
  ``d`` disarms the heartbeat timeout (the loop ended; the bridge is shutting down).

Stop and release = SET_VELOCITY 0, 0 (host) then SET_JOYSTICK with the user-control flag and
STOP data stream, the bridge's own way out. Serial port ownership: the guardian holds no fd of
the port while the bridge runs (the bridge reopens its port on errors, and a simulator's pty
moves); it opens the configured ``port`` by path when it must act (Linux lets two processes
open a tty; when the bridge is dead its fd is already closed), retrying every 50 ms for
``guardian.retry_s``. The chair's own command timeout (WHILL: ~0.3 s without commands; the
simulator's ``command_timeout_s``) is the last line: it brakes, but leaves host control taken.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import subprocess
import sys
import time

HEARTBEAT, RELEASED, DISARM = b"h", b"q", b"d"
PF_EXITING = 0x4  # include/linux/sched.h: the task is in do_exit
POLL_S = 0.02  # how often a late bridge is looked at again


def _log(msg: str) -> None:
    try:
        print(f"[guardian {time.monotonic():.3f}] {msg}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass  # (a hung-up terminal: keep guarding)


def stop_frames() -> bytes:
    from jaxwheel.bridge import protocol as P

    return (P.cmd_velocity(0, 0) + P.cmd_joystick(0, 0, P.USER_CONTROL_USER)
            + P.cmd_stop_stream())


def stop_and_release(port: str, retry_s: float, baudrate: int = 38400) -> float | None:
    """Zero, release, stop the stream on ``port``; the monotonic time written, or None."""
    import serial

    frames = stop_frames()
    deadline = time.monotonic() + retry_s
    while True:
        try:
            with serial.Serial(port, baudrate, timeout=0, write_timeout=0.2) as link:
                link.write(frames)
                link.flush()
            return time.monotonic()
        except (serial.SerialException, OSError, ValueError) as exc:
            if time.monotonic() > deadline:
                _log(f"could not stop the chair on {port}: {exc}")
                return None
            time.sleep(0.05)


def exiting(pid: int) -> bool:
    """Whether process ``pid`` is dying or gone (Linux ``/proc/<pid>/stat``: state Z/X or the
    PF_EXITING flag); False where that cannot be read otherwise."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return True
    except (OSError, IndexError):
        return False
    return fields[0] in (b"Z", b"X") or bool(int(fields[6]) & PF_EXITING)


def _next_wait(armed: bool, last: float, now: float, dying_check_s: float) -> float | None:
    if not armed:
        return None
    late_at = last + dying_check_s
    return late_at - now if now < late_at else POLL_S


def guard(fd: int, port: str, timeout_s: float, retry_s: float, bridge_pid: int,
          dying_check_s: float) -> int:
    """Watch the pipe ``fd`` until EOF (module docstring); 0 = nothing to do or done."""
    import serial  # noqa: F401 - imported now, not when the chair must be stopped

    stop_frames()  # (the frame builders imported too)
    armed = released = acted = False
    last = time.monotonic()
    while True:
        wait = _next_wait(armed, last, time.monotonic(), dying_check_s)
        ready, _, _ = select.select([fd], [], [], wait)
        now = time.monotonic()
        if not ready:  # armed, and the heartbeat is late
            if exiting(bridge_pid):
                _log(f"the bridge is exiting ({now - last:.3f} s since its last heartbeat): "
                     "stopping the chair")
                _act(port, retry_s, now)
                return 0
            if now - last >= timeout_s:  # alive, but no tick for timeout_s: it hangs
                _log(f"no heartbeat from the bridge for {now - last:.3f} s: stopping the chair")
                _act(port, retry_s, now)
                acted, armed = True, False
                try:
                    os.kill(bridge_pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
            continue
        data = os.read(fd, 4096)
        if not data:
            break
        if HEARTBEAT in data:
            armed, last = True, now
        if DISARM in data:
            armed = False
        if RELEASED in data:
            released, armed = True, False
    if released:
        return 0
    _log("the bridge is gone without releasing the chair: stopping it")
    if acted:
        _log("(stopped once already after the missed heartbeats; again now)")
    return 0 if _act(port, retry_s, time.monotonic()) else 1


def _act(port: str, retry_s: float, since: float) -> bool:
    written = stop_and_release(port, retry_s)
    if written is not None:
        _log(f"zero velocity and release written to {port} {1e3 * (written - since):.1f} ms "
             "after it was noticed")
    return written is not None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="jaxwheel-guardian")
    ap.add_argument("--fd", type=int, required=True, help="read end of the heartbeat pipe")
    ap.add_argument("--port", required=True)
    ap.add_argument("--timeout", type=float, required=True, help="heartbeat timeout, s")
    ap.add_argument("--retry", type=float, required=True, help="s to retry opening the port")
    ap.add_argument("--bridge-pid", type=int, required=True)
    ap.add_argument("--dying-check", type=float, required=True,
                    help="s after a missed heartbeat to look whether the bridge is exiting")
    args = ap.parse_args(argv)
    # A terminal's Ctrl-C, hang-up or quit goes to the bridge; the guardian outlives it.
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGQUIT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    return guard(args.fd, args.port, args.timeout, args.retry, args.bridge_pid, args.dying_check)


class Guardian:
    """The bridge's side: spawns the guardian process and writes to its pipe (never blocks:
    a full pipe only means the guardian is behind, and heartbeats are idempotent)."""

    def __init__(self, port: str, heartbeat_timeout_s: float, retry_s: float,
                 dying_check_s: float) -> None:
        read_fd, self.fd = os.pipe()  # (both non-inheritable: the planner process gets neither)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "jaxwheel.bridge.guardian", "--fd", str(read_fd),
                 "--port", port, "--timeout", repr(heartbeat_timeout_s), "--retry", repr(retry_s),
                 "--bridge-pid", str(os.getpid()), "--dying-check", repr(dying_check_s)],
                pass_fds=(read_fd,), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                start_new_session=True)  # its own session: no terminal signal reaches it
        finally:
            os.close(read_fd)
        os.set_blocking(self.fd, False)
        self.problem = ""

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _write(self, what: bytes, wait_s: float = 0.0) -> None:
        """Write ``what``; a full pipe drops a heartbeat (``wait_s`` 0), a control message waits
        up to ``wait_s`` for room (the guardian reads all the time)."""
        deadline = time.monotonic() + wait_s
        while self.fd >= 0:
            try:
                os.write(self.fd, what)
                return
            except BlockingIOError:
                left = deadline - time.monotonic()
                if left <= 0:
                    if wait_s > 0:
                        self.problem = self.problem or "guardian not reading its pipe"
                    return
                select.select([], [self.fd], [], left)
            except OSError as exc:  # the guardian died: the bridge runs on, unguarded
                self.problem = self.problem or f"guardian process gone ({exc})"
                return

    def beat(self) -> None:
        self._write(HEARTBEAT)

    def disarm(self) -> None:
        self._write(DISARM, wait_s=1.0)

    def released(self) -> None:
        self._write(RELEASED, wait_s=1.0)

    def close(self, wait_s: float = 2.0) -> None:
        """Close the pipe (the guardian acts unless :meth:`released` came first) and reap it."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1
        try:
            self.proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            pass


if __name__ == "__main__":
    sys.exit(main())
