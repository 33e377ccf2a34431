"""Serve an emulated device (emulator.Device) on a pseudo-terminal or a localhost TCP port.

The pseudo-terminal's slave end stays open for the server's whole life (so a host can open and
close the port as often as it likes without the master seeing EIO), in raw mode (no echo, no
CR/LF translation).  TCP serves one connection at a time on 127.0.0.1.  ``serve`` returns when
``stop`` is set (SIGTERM or SIGINT in ``nanopos emulate``).
"""

from __future__ import annotations

import errno
import os
import select
import socket
import threading
import time

from nanopos_cli.backends.emulator import Device
from nanopos_cli.backends.protocol import MAX_LINE, split_lines

IDLE_TICK_S = 0.01          # the device's watchdog runs at least this often


class PtyEndpoint:
    def __init__(self):
        import tty
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.address = os.ttyname(self.slave)

    def fileno(self) -> int:
        return self.master

    def read(self) -> bytes:
        try:
            return os.read(self.master, 65536)
        except OSError as exc:
            if exc.errno == errno.EIO:        # nobody holds the slave: not while we do
                return b""
            raise

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self.master, view)
            view = view[n:]

    def close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


def answer(device: Device, buf: bytes, write, clock) -> bytes:
    """Reply to every complete line of ``buf`` (late by the injected delay); the rest."""
    lines, rest = split_lines(buf)
    for line in lines:
        out = device.handle(line, clock())
        if out is not None:
            if device.faults.delay_s:
                time.sleep(device.faults.delay_s)
            write(out)
        device.advance()        # an operation accepted: simulated once its reply is out
    # an overlong line is dropped, and what follows it up to the line's end is refused with
    # it (a NUL heads it): the tail of a long line is never taken for a request
    return b"\0" if len(rest) > MAX_LINE else rest


def serve(device: Device, endpoint, stop: threading.Event, clock=time.monotonic) -> None:
    """Answer requests on a pty endpoint until ``stop`` is set."""
    buf = b""
    while not stop.is_set():
        ready = select.select([endpoint], [], [], IDLE_TICK_S)[0]
        device.tick(clock())
        if not ready:
            continue
        data = endpoint.read()
        if not data:
            time.sleep(IDLE_TICK_S)
            continue
        buf = answer(device, buf + data, endpoint.write, clock)


def serve_tcp(device: Device, port: int, stop: threading.Event, ready=None,
              clock=time.monotonic) -> None:
    """Answer requests on 127.0.0.1:port (0: any free port; ``ready(port)`` is told which)."""
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", port))
    srv.listen(1)
    srv.settimeout(IDLE_TICK_S * 10)
    if ready:
        ready(srv.getsockname()[1])
    try:
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except socket.timeout:
                continue
            with conn:
                conn.settimeout(IDLE_TICK_S)
                buf = b""
                while not stop.is_set():
                    device.tick(clock())
                    try:
                        data = conn.recv(65536)
                    except socket.timeout:
                        continue
                    except OSError:
                        break
                    if not data:
                        break
                    buf = answer(device, buf + data, conn.sendall, clock)
                    if device.faults.disconnect_after and \
                            device.requests >= device.faults.disconnect_after:
                        break                 # the cable is pulled
    finally:
        srv.close()
