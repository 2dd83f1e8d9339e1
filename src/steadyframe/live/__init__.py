"""Live stabilization: a capture loop, the operator's web view and an API for robot software.

* :class:`LiveStabilizer` frames and timestamps in, stabilized frames (with the
  3x3 transform and the added latency) out; thread-safe, no global state.
* :class:`LiveCapture` reads a camera, URL, file or image folder in real time,
  dropping frames rather than queueing them and reconnecting with backoff.
* :class:`LiveSession` ties capture, stabilizer, recorder and viewers together.
* :class:`LiveServer` serves the operator page, MJPEG streams, stats, controls.

See ``docs/live.md``; the command line is ``steadyframe live``.
"""

from ._capture import CapturedFrame, LiveCapture, SimulatedCamera
from ._server import LiveServer, is_loopback, parse_serve
from ._session import FrameHub, LiveSession
from ._stabilizer import LiveFrame, LiveStabilizer

__all__ = [
    "CapturedFrame",
    "FrameHub",
    "LiveCapture",
    "LiveFrame",
    "LiveServer",
    "LiveSession",
    "LiveStabilizer",
    "SimulatedCamera",
    "is_loopback",
    "parse_serve",
]
