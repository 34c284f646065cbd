"""Recordings for robotics tools: ``run.mcap`` (Foxglove's schemas, or ROS 2 messages for
``ros2 bag``), the same channels live over Foxglove's WebSocket, and the export of an
existing run directory. ``record.py`` watches the world; ``foxglove_sink.py`` and ``ros2.py``
encode; ``export.py`` reads a run directory back; ``layout.py`` writes the Foxglove layout
in ``docs/``. The world never imports this package: the stage hooks it in.
"""


from agc.hil.errors import HarnessError


class McapError(HarnessError):
    """A recording that cannot be made (a port in use, a directory that is no run's); the
    message is one line."""
