"""The leader's firmware app: (d, alpha) from the radio, controller (23), link-loss watchdog."""
