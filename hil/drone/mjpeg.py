"""The drone camera as an MJPEG-over-HTTP stream (real-time mode), for any viewer: a browser,
``cv2.VideoCapture("http://127.0.0.1:PORT/stream")``, VLC.

Serves ``/`` (a page showing the stream), ``/stream`` (multipart/x-mixed-replace JPEG
frames, each sent as it is rendered) and ``/frame.jpg`` (the latest frame). Listens on
loopback only. Runs on its own threads; it only reads the rig's latest frame.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

BOUNDARY = "agcframe"
PAGE = b"<html><body style='margin:0;background:#222'><img src='/stream'></body></html>"


def start_mjpeg(latest: Callable[[], bytes | None], port: int = 0) -> ThreadingHTTPServer:
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *_args) -> None:
            pass

        def do_GET(self) -> None:  # noqa: N802 - the http.server API
            if self.path == "/":
                self._reply("text/html", PAGE)
            elif self.path == "/frame.jpg":
                frame = latest()
                if frame is None:
                    self.send_error(503, "no frame yet")
                else:
                    self._reply("image/jpeg", frame)
            elif self.path == "/stream":
                self._stream()
            else:
                self.send_error(404)

        def _reply(self, kind: str, body: bytes) -> None:
            self.send_response(200)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def _stream(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
            self.end_headers()
            last = None
            try:
                while True:
                    frame = latest()
                    if frame is None or frame is last:
                        time.sleep(0.005)
                        continue
                    last = frame
                    self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                                     f"Content-Length: {len(frame)}\r\n\r\n".encode())
                    self.wfile.write(frame + b"\r\n")
            except (BrokenPipeError, ConnectionResetError):
                return

    server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server
