"""load_gray: one documented conversion to 8-bit gray, and one clear error per bad file."""

import os
import threading

import numpy as np
import pytest
from PIL import Image

from harris_fpga.image import MIN_SIZE, ImageError, default_image_path, load_gray
from tests.images import png_declaring


def _rgb(h=6, w=8, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _luma(rgb):
    """ITU-R 601-2 luma, as the module documents it (Pillow rounds its fixed-point version)."""
    r, g, b = (rgb[..., i].astype(np.float64) for i in range(3))
    return r * 299 / 1000 + g * 587 / 1000 + b * 114 / 1000


def test_default_image():
    path = default_image_path()
    gray = load_gray(path)
    assert gray.shape == (240, 320) and gray.dtype == np.uint8
    assert path.stat().st_size < 60_000
    # A real photo, not a flat test card.
    assert gray.std() > 30 and len(np.unique(gray)) > 200


def test_gray_is_unchanged(tmp_path):
    a = _rgb()[..., 0]
    Image.fromarray(a, mode="L").save(tmp_path / "g.png")
    np.testing.assert_array_equal(load_gray(tmp_path / "g.png"), a)


def test_rgb_is_601_luma(tmp_path):
    rgb = _rgb()
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "c.png")
    gray = load_gray(tmp_path / "c.png")
    assert gray.shape == rgb.shape[:2] and gray.dtype == np.uint8
    assert np.abs(gray - _luma(rgb)).max() <= 1


def test_alpha_is_ignored(tmp_path):
    rgb = _rgb()
    alpha = np.random.default_rng(1).integers(0, 256, rgb.shape[:2], dtype=np.uint8)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "c.png")
    Image.fromarray(np.dstack([rgb, alpha]), mode="RGBA").save(tmp_path / "ca.png")
    np.testing.assert_array_equal(load_gray(tmp_path / "ca.png"), load_gray(tmp_path / "c.png"))
    la = np.dstack([rgb[..., 0], alpha])
    Image.fromarray(la, mode="LA").save(tmp_path / "la.png")
    np.testing.assert_array_equal(load_gray(tmp_path / "la.png"), rgb[..., 0])


def test_palette_goes_through_its_colours(tmp_path):
    rgb = _rgb()
    image = Image.fromarray(rgb, mode="RGB").quantize(16)
    image.save(tmp_path / "p.png")
    colours = np.asarray(image.convert("RGB"))
    assert np.abs(load_gray(tmp_path / "p.png") - _luma(colours)).max() <= 1


@pytest.mark.parametrize("suffix", ["png", "tif"])
def test_sixteen_bit_keeps_top_byte(tmp_path, suffix):
    a = (np.arange(4 * 256, dtype=np.uint16).reshape(4, 256) * 64)
    Image.fromarray(a).save(tmp_path / f"w.{suffix}")
    assert Image.open(tmp_path / f"w.{suffix}").mode.startswith("I;16")
    np.testing.assert_array_equal(load_gray(tmp_path / f"w.{suffix}"), (a >> 8).astype(np.uint8))


def test_32_bit_integer_taken_as_16_bit(tmp_path):
    a = np.array([[-5, 0, 255, 256], [40000, 65535, 70000, 1 << 20]], dtype=np.int32)
    Image.fromarray(a, mode="I").save(tmp_path / "i.tif")
    np.testing.assert_array_equal(load_gray(tmp_path / "i.tif"),
                                  [[0, 0, 0, 1], [156, 255, 255, 255]])


def test_bilevel_and_cmyk(tmp_path):
    bits = (_rgb()[..., 0] > 127)
    Image.fromarray(bits).save(tmp_path / "b.png")
    np.testing.assert_array_equal(load_gray(tmp_path / "b.png"), bits * 255)
    Image.fromarray(_rgb(), mode="RGB").convert("CMYK").save(tmp_path / "k.jpg")
    assert load_gray(tmp_path / "k.jpg").shape == (6, 8)


def test_exif_orientation_is_applied(tmp_path):
    image = Image.fromarray(_rgb(6, 8), mode="RGB")
    exif = Image.Exif()
    exif[0x0112] = 6        # "rotate 90° clockwise to display"
    image.save(tmp_path / "o.jpg", exif=exif)
    assert load_gray(tmp_path / "o.jpg").shape == (8, 6)


def test_first_frame_of_animation(tmp_path):
    frames = [Image.new("L", (4, 3), v) for v in (10, 200)]
    frames[0].save(tmp_path / "a.gif", save_all=True, append_images=frames[1:])
    np.testing.assert_array_equal(load_gray(tmp_path / "a.gif"), np.full((3, 4), 10))


def test_minimum_size_accepted(tmp_path):
    Image.new("L", (MIN_SIZE, MIN_SIZE), 7).save(tmp_path / "m.png")
    assert load_gray(tmp_path / "m.png").shape == (MIN_SIZE, MIN_SIZE)


def _bad_files(tmp_path):
    good = default_image_path().read_bytes()
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "text.jpg").write_text("not a picture\n")
    (tmp_path / "truncated.jpg").write_bytes(good[:len(good) // 2])
    (tmp_path / "zero.png").write_bytes(png_declaring(0, 0))
    Image.new("L", (1, 1)).save(tmp_path / "one.png")
    Image.new("L", (5, 1)).save(tmp_path / "line.png")
    (tmp_path / "folder.png").mkdir()
    return {
        "missing.png": "no such file",
        "empty.jpg": "empty",
        "text.jpg": "not an image",
        "truncated.jpg": "truncated",
        "zero.png": "not an image",
        "one.png": "1×1",
        "line.png": "5×1",
        "folder.png": "directory",
    }


def test_bad_files(tmp_path):
    for name, words in _bad_files(tmp_path).items():
        with pytest.raises(ImageError) as info:
            load_gray(tmp_path / name)
        message = str(info.value)
        assert words in message, (name, message)
        assert name in message and "\n" not in message
        assert isinstance(info.value, ValueError)


def _fifo_fed(path, data):
    """A FIFO at ``path`` that a thread writes ``data`` into once a reader opens it."""
    os.mkfifo(path)

    def feed():
        with open(path, "wb") as pipe:
            pipe.write(data)

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    return writer


def test_a_pipe_is_read_whole(tmp_path):
    rgb = _rgb(40, 30)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "c.png")
    # Larger than a pipe's 64 KiB buffer, so that it comes in several reads.
    Image.fromarray(_rgb(200, 300, seed=2), mode="RGB").save(tmp_path / "big.png")
    for name in ("c.png", "big.png"):
        writer = _fifo_fed(tmp_path / f"{name}.fifo", (tmp_path / name).read_bytes())
        np.testing.assert_array_equal(load_gray(tmp_path / f"{name}.fifo"),
                                      load_gray(tmp_path / name))
        writer.join(timeout=10)
    assert (tmp_path / "big.png").stat().st_size > 65536


def test_an_empty_pipe_and_a_device_are_named_so(tmp_path):
    writer = _fifo_fed(tmp_path / "empty.fifo", b"")
    with pytest.raises(ImageError, match="empty.fifo: nothing came through the pipe$"):
        load_gray(tmp_path / "empty.fifo")
    writer.join(timeout=10)
    with pytest.raises(ImageError, match="^/dev/null: a device, not an image file or a pipe$"):
        load_gray("/dev/null")
