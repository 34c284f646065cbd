"""The hardware-in-the-loop world: plants, emulated devices on ptys, the lockstep clock,
scenarios, recorder and plots. Imports firmware codecs; firmware never imports it."""
