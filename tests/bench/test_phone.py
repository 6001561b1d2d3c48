"""The phone-photo benchmark: the photo it makes and the figures it measures, on a tiny size."""

import numpy as np
from PIL import Image

from harris_fpga.bench.phone import measure_phone, phone_photo, table


def test_photo_is_a_textured_jpeg(tmp_path):
    phone_photo(tmp_path / "p.jpg", (400, 300))
    image = Image.open(tmp_path / "p.jpg")
    assert image.format == "JPEG" and image.size == (400, 300)
    gray = np.asarray(image.convert("L"), dtype=float)
    assert np.abs(np.diff(gray, axis=1)).mean() > 3          # noise, not a smooth upscale


def test_measures_three_runs(tmp_path):
    figures = measure_phone(tmp_path, lambda message: None, size=(24, 16))
    for name in ("first", "cached", "logged"):
        run = figures[name]
        assert run["wall_s"] > 0 and run["peak_rss_bytes"] > 10 ** 7
        assert 0 < run["cpu_s"] and run["load_average"] >= 0
        assert run["bit_exact"] is True and run["backend"] == "pysim"
        assert run["choice"].startswith("backend: pysim (chosen:")
        assert {"run_s", "decode_s", "dashboard_s", "check_wait_s"} <= set(run["timings"])
    assert figures["logged"]["rrd_bytes"] > 0
    assert figures["logged"]["timings"]["dashboard_s"] > 0
    assert "| default options, model cached |" in table(figures)
