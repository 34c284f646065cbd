"""The root of every exception agc raises on purpose, and the link codecs' family.

Standard library only: ``link/`` is the bottom of the import graph and runs on the robot.
A command line catches ``AgcError`` once and prints its message, which is one clear line;
anything else that escapes is a bug and keeps its traceback. Each package has its family
root, and every error class derives from one of them (``tests/test_errors.py`` checks)::

    AgcError
    ├── LinkError            agc.link.errors: frames, messages, keys, authentication
    ├── FirmwareError        agc.firmware.errors: config, ports, clock, devices, security
    ├── GroundStationError   agc.groundstation.errors: calibration, video, waypoints, page
    └── HarnessError         agc.hil.errors: scenarios, run directories, the time master

A class keeps a standard base where that is what it is and callers catch it so (``PortError``
is an ``OSError``, ``MessageError`` a ``ValueError``).
"""

from __future__ import annotations


class AgcError(Exception):
    """Something agc refuses or cannot do; ``str()`` is one line naming what and why."""


class LinkError(AgcError):
    """Bytes, keys or commands the link codecs refuse (``agc.link``)."""
