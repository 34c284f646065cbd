"""The drone in the world: the emulated ArduCopter (``copter``, ``autopilot``) and its MAVLink
link (``mavlink_link``), its downward camera (``camera``), the rig that puts both on the
world's clock and ptys (``rig``), the MJPEG stream of real-time runs, and ``agc-hil copter``."""
