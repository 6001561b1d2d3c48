"""A streaming Harris corner detector in Amaranth HDL, with its bit-exact golden model."""

from .config import HarrisConfig

__all__ = ["HarrisConfig"]
