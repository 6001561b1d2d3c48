"""The argument parser of every command line: bad input is one line on stderr and exit
status 2, not argparse's usage block, so that a script or a log sees the reason alone.
"""

import argparse

__all__ = ["OneLineParser", "int_in"]


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are ``PROG: error: MESSAGE``, one line, exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def int_in(lo, hi=None):
    """An integer option in ``lo..hi`` (at least ``lo`` without ``hi``), said in one line
    when it is not.
    """
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            bound = f"at least {lo}" if hi is None else f"in {lo}..{hi}"
            raise argparse.ArgumentTypeError(f"must be {bound}, not {value}")
        return value
    return parse
