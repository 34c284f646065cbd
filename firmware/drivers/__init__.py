"""Client sides of the robot's devices. Each protocol's codec (no I/O) sits beside its driver,
so the harness can emulate the device from the other side with the same code."""
