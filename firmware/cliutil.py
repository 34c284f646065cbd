"""What every agc command line shares. Standard library only, so the firmware can use it."""

from __future__ import annotations

import argparse


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one clear line (``PROG: error: ...``) and exit 2,
    instead of argparse's usage block."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")
