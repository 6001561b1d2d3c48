"""Decoding of raw stream payloads (as integers) into numpy fields."""

import numpy as np
from amaranth.hdl import Shape

__all__ = ["unpack"]


def unpack(words, layout):
    """Split raw payload integers into one int64 array per field of a flat struct layout.

    Parameters
    ----------
    words : sequence of int
        Payload values as unsigned integers (any width).
    layout : amaranth.lib.data.StructLayout
        Layout whose fields are plain signed or unsigned shapes.
    """
    words = list(words)
    fields = {}
    for name, field in layout:
        shape = Shape.cast(field.shape)
        mask = (1 << field.width) - 1
        raw = np.array([(w >> field.offset) & mask for w in words], dtype=np.int64)
        if shape.signed:
            raw = np.where(raw >> (field.width - 1) & 1, raw - (1 << field.width), raw)
        fields[name] = raw
    return fields
