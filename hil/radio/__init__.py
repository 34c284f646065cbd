"""The radio emulator: XBee Series 1 modules on ptys (``emulated_xbee``), the 2.4 GHz air
between them (``air``, ``csma``), the pcap capture, and ``agc-air`` (``cli``, ``site``).
Harness only: a robot image never holds it (the codecs it speaks are in ``agc.link``)."""
