"""IEEE 802.15.4 as the team uses it: XBee API frames, MAC frames, the application messages
(codecs, no I/O, standard library only, shared by firmware, ground station and harness), and
emulated XBee radios on ptys with the air between them (``agc-air``)."""
