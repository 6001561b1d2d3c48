"""The frames every benchmark section runs on: scikit-image's bundled photos, in 8-bit gray.

All of them ship inside the scikit-image wheel, so the benchmark needs no network. Colour
photos are reduced to gray by Pillow's ``convert("L")`` (ITU-R 601-2 luma), the same
conversion :mod:`harris_fpga.image` applies to a user's file.
"""

import numpy as np
from PIL import Image

__all__ = ["PHOTOS", "photo", "frame", "centre_crop"]

#: The bundled photographs of real scenes (scikit-image's synthetic images, such as
#: ``checkerboard``, ``colorwheel``, ``logo`` or ``binary_blobs``, are left out, and so are
#: those that the wheel does not carry and would download), by the name the tables use.
PHOTOS = ("astronaut", "brick", "camera", "cell", "chelsea", "clock", "coffee", "coins",
          "grass", "gravel", "hubble_deep_field", "immunohistochemistry", "microaneurysms",
          "moon", "motorcycle_left", "page", "retina", "rocket", "text")

#: The photo the timed frames are cut from.
_TIMED_PHOTO = "astronaut"


def _to_gray(array):
    array = np.asarray(array)
    if array.ndim == 2 and array.dtype == np.uint8:
        return array
    return np.asarray(Image.fromarray(array).convert("L"), dtype=np.uint8)


def photo(name):
    """One of :data:`PHOTOS` as a 2-D uint8 array.

    Raises
    ------
    ValueError
        If ``name`` is not in :data:`PHOTOS`.
    """
    import skimage.data
    if name not in PHOTOS:
        raise ValueError(f"photo must be one of {', '.join(PHOTOS)}, not {name!r}")
    if name == "motorcycle_left":
        return _to_gray(skimage.data.stereo_motorcycle()[0])
    return _to_gray(getattr(skimage.data, name)())


def centre_crop(gray, width, height):
    """The ``width``×``height`` window at the centre of ``gray`` (clipped to its size)."""
    h, w = gray.shape
    width, height = min(width, w), min(height, h)
    top, left = (h - height) // 2, (w - width) // 2
    return np.ascontiguousarray(gray[top:top + height, left:left + width])


def frame(width, height):
    """A ``width``×``height`` gray frame of real content for the timed runs.

    The astronaut photo is cropped about its centre to the frame's aspect ratio and resized
    with a Lanczos filter, so that every frame size shows the same scene.
    """
    if not (isinstance(width, int) and isinstance(height, int) and width >= 2 and height >= 2):
        raise ValueError(f"a frame must be at least 2×2 pixels, not {width!r}×{height!r}")
    gray = photo(_TIMED_PHOTO)
    h, w = gray.shape
    if w * height > h * width:                      # too wide: keep the full height
        gray = centre_crop(gray, h * width // height, h)
    else:
        gray = centre_crop(gray, w, w * height // width)
    resized = Image.fromarray(gray).resize((width, height), Image.Resampling.LANCZOS)
    return np.asarray(resized, dtype=np.uint8)
