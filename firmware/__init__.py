"""Robot firmware: the runtime shared by the leader and follower apps (board, clock,
scheduler, device drivers) and the paper's control laws. Standard library and pyserial only;
never imports ``hil``, ``groundstation``, numpy or OpenCV."""

__version__ = "0.1.0"
