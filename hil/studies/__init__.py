"""Built-in sweeps (``agc-hil sweep NAME``): studies of the paper's claims, with statistics
over seeds. See ``docs/sweeps.md``."""
