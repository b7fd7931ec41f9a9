"""The link to the chair through the ``whill`` SDK (pywhill 1.5.0 ``ComWHILL``), with workarounds.

What we use of the SDK: ``ComWHILL(port, timeout)`` opens the serial port (38400 8N1; works
unchanged on a pseudo-terminal), its command senders (``send_power_on``, ``start_data_stream``,
``send_velocity``, ``send_joystick``, ``release_joystick``) and its payload decoder
(``whill_packet.dispatch_payload``, which fills ``right_motor``, ``left_motor``, ``battery``,
``power_status``, ``error_code`` and fires the registered callbacks).

What we replace, and why (reference.md section 4):

- ``stop_data_stream()`` raises ``KeyError`` (STOP is missing from the SDK's length table): we
  write the STOP frame ``af 02 01 ac`` ourselves.
- ``refresh()`` zeroes ``power_status`` and ``error_code`` on every call (so they read 0 between
  frames), and its ``receive_data`` blocks on a partial frame and cannot count corrupt ones: we
  never call it. Bytes are read with a timeout and fed to our streaming
  :class:`~jaxwheel.bridge.protocol.FrameParser` (resynchronises, counts bad frames), and only
  valid payloads are dispatched to the SDK's decoder.
- Serial errors (a pulled cable, the pty closing) surface as :class:`LinkError` from
  :meth:`WhillLink.poll` and the senders; the link is then closed and can be reopened.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from jaxwheel.bridge import protocol as P
from jaxwheel.errors import JaxwheelError


class LinkError(JaxwheelError):
    """The serial link failed (open, read or write)."""


class WhillLink:
    """One serial connection to a WHILL Model CR/CR2.

    ``on_data_set_1(ds: DataSet1, received_monotonic: float)`` is called for each valid data-set-1
    frame (from whichever thread calls :meth:`poll`).
    """

    def __init__(self, port: str, tread: float, stream_interval_ms: int = 20,
                 read_timeout_s: float = 0.02, frame_stale_s: float = 0.1,
                 on_data_set_1: Callable[[P.DataSet1, float], None] | None = None,
                 power_on: bool = True) -> None:
        self.port = port
        self.tread = float(tread)
        self.stream_interval_ms = int(stream_interval_ms)
        self.read_timeout_s = float(read_timeout_s)
        self.on_data_set_1 = on_data_set_1
        self.power_on = power_on
        self.parser = P.FrameParser(P.CHAIR_PAYLOAD_LENGTHS, stale_after_s=frame_stale_s)
        self.whill = None
        self.power_on_replies = 0
        self.data_frames = 0
        self.opens = 0
        self._write_lock = threading.Lock()
        self.last_write_s = 0.0
        self.last_command = (0.0, 0.0)  # (v, w) of the last motion command written

    # ---- connection
    @property
    def connected(self) -> bool:
        return self.whill is not None

    def open(self) -> None:
        """Open the port, power the chair on and start data set 1; raises :class:`LinkError`."""
        from serial import SerialException
        from whill import ComWHILL

        self.close()
        try:
            whill = ComWHILL(port=self.port, timeout=self.read_timeout_s)
        except (SerialException, OSError, ValueError) as exc:
            raise LinkError(f"serial port {self.port!r}: cannot open ({exc})") from None
        # Non-blocking writes: with a write timeout, pyserial waits for the port to be
        # writable again *after* a complete write, which on a pty took 25-450 ms at times on a
        # loaded machine (measured; writes of 0.1 ms otherwise) and then even raised a timeout
        # for a command that had been written. A command frame that does not fit at once
        # means the chair is not reading: a short write is a link error.
        whill.com.write_timeout = 0
        whill.register_callback("power_on", self._on_power_on)
        self.whill = whill
        self.parser.reset()
        self.opens += 1
        try:
            with self._write_lock:
                whill.com.reset_input_buffer()  # stale frames queued while nobody listened
                if self.power_on:
                    whill.send_command([whill.CommandID.SET_POWER, whill.PowerCommand.ON])
                whill.start_data_stream(self.stream_interval_ms, data_set_number=P.DATA_SET_1,
                                        speed_mode=4)
        except (SerialException, OSError) as exc:
            self._fail(f"serial port {self.port!r}: write failed ({exc})")

    def close(self) -> None:
        whill, self.whill = self.whill, None
        if whill is not None:
            try:
                whill.com.close()
            except Exception:  # noqa: BLE001 - closing a dead port must not raise
                pass

    def _fail(self, message: str):
        self.close()
        raise LinkError(message)

    def _on_power_on(self) -> None:
        self.power_on_replies += 1

    # ---- receive
    def poll(self) -> int:
        """Read what has arrived (waiting up to the read timeout for one byte); returns the number
        of data-set-1 frames handled. Raises :class:`LinkError` when the port fails."""
        from serial import SerialException
        from whill import whill_packet

        whill = self.whill
        if whill is None:
            raise LinkError(f"serial port {self.port!r}: not open")
        try:
            waiting = whill.com.in_waiting
            data = whill.com.read(max(1, waiting))
        except (SerialException, OSError, TypeError) as exc:
            # TypeError: pyserial on a port closed under it (fd None) from another thread.
            self._fail(f"serial port {self.port!r}: read failed ({exc})")
        now = time.monotonic()
        handled = 0
        for payload in self.parser.feed(data, now):
            if payload[0] == P.DATA_SET_1:
                try:
                    ds = P.decode_data_set_1(payload)
                except P.ProtocolError:
                    continue
                whill_packet.dispatch_payload(whill, list(payload))
                self.data_frames += 1
                handled += 1
                if self.on_data_set_1 is not None:
                    self.on_data_set_1(ds, now)
            else:
                whill_packet.dispatch_payload(whill, list(payload))
        return handled

    # ---- send
    def _send(self, fn, *args, expect_bytes: int | None = None) -> None:
        from serial import SerialException

        whill = self.whill
        if whill is None:
            raise LinkError(f"serial port {self.port!r}: not open")
        start = time.monotonic()
        try:
            with self._write_lock:
                written = fn(whill, *args)
        except (SerialException, OSError, TypeError) as exc:
            self._fail(f"serial port {self.port!r}: write failed ({exc})")
        finally:
            self.last_write_s = time.monotonic() - start  # (lock, write, GIL; for the stats)
        if expect_bytes is not None and written != expect_bytes:
            self._fail(f"serial port {self.port!r}: short write ({written} of {expect_bytes} "
                       "bytes): the chair is not reading")

    def send_velocity(self, v: float, w: float) -> tuple[int, int]:
        """SET_VELOCITY with host control; (v, w) -> protocol units (NaN -> 0)."""
        front, side = P.velocity_units(v, w, self.tread)
        self._send(lambda wh: wh.send_velocity(front=front, side=side),
                   expect_bytes=len(P.cmd_velocity(front, side)))
        self.last_command = (float(v), float(w)) if front or side else (0.0, 0.0)
        return front, side

    def send_stop(self) -> None:
        self._send(lambda wh: wh.send_velocity(front=0, side=0),
                   expect_bytes=len(P.cmd_velocity(0, 0)))
        self.last_command = (0.0, 0.0)

    def release(self) -> None:
        """Zero velocity, then hand control back to the chair's joystick (user-control flag)."""
        self._send(lambda wh: (wh.send_velocity(front=0, side=0), wh.release_joystick()))
        self.last_command = (0.0, 0.0)

    def stop_data_stream(self) -> None:
        """Workaround: the SDK's own stop_data_stream() raises KeyError."""
        self._send(lambda wh: wh.com.write(P.cmd_stop_stream()))
