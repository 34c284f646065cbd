"""IEEE 802.15.4 as the team uses it, the part that runs on a robot: XBee API frames, MAC
frames, the application messages and their authentication. Codecs only: no I/O, standard
library only, shared by firmware, ground station and harness. The emulated radios and the
air between them are the harness's (``agc.hil.radio``)."""
