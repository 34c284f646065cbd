"""The drone camera's renderer in a process of its own, for real-time runs.

The world's thread asks for a frame (``ask``: the camera's pose and the robots' tops) and,
later, takes its JPEG when it is ready (``ready``, ``take``), over one pipe: no thread on
the world's side, so nothing there ever holds the interpreter's lock the world's thread
waits for (a pool's helper threads would, and at normal priority they can be made to wait
for a core while holding it). Forked, so it needs no imports and no main module to run
again; the harness starts it before the world's process has other threads.

Not modelled: nothing; this is plumbing. The frames are the renderer's own
(``hil/drone/camera.py``), drawn from a copy of it (its noise its own).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
from multiprocessing.connection import Connection

import cv2

from agc.hil.drone.camera import DroneCameraRenderer, RobotTop

JPEG_QUALITY = 85
STOP_TIMEOUT_S = 5.0


class RenderProcess:
    def __init__(self, renderer: DroneCameraRenderer) -> None:
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(child, renderer), daemon=True,
                                   name="drone-camera")
        self.process.start()
        child.close()
        self.gone = False
        """The process has died (killed): no more frames come."""

    def ask(self, east_m: float, north_m: float, altitude_m: float, yaw_rad: float,
            robots: list[RobotTop]) -> bool:
        """Ask for one frame; False if the process is gone."""
        if not self.gone:
            try:
                self._conn.send((east_m, north_m, altitude_m, yaw_rad, robots))
            except OSError:
                self.gone = True
        return not self.gone

    def ready(self) -> bool:
        """A frame (or the process's end) waits to be taken."""
        return not self.gone and self._conn.poll()

    def take(self) -> bytes:
        """The JPEG asked for (b"" if it could not be compressed, or the process is gone)."""
        try:
            return self._conn.recv_bytes()
        except (EOFError, OSError):
            self.gone = True
            return b""

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._conn.send(None)
        self.process.join(STOP_TIMEOUT_S)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self._conn.close()


def _serve(conn: Connection, renderer: DroneCameraRenderer) -> None:
    """The process: a frame for each request, until None or the pipe's end."""
    # Ctrl-C reaches the terminal's whole process group: the world stops the run, and this
    # process with it, in order
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    while True:
        try:
            asked = conn.recv()
        except (EOFError, OSError):
            return
        if asked is None:
            return
        image = renderer.render(*asked)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        try:
            conn.send_bytes(jpeg.tobytes() if ok else b"")
        except OSError:
            return
