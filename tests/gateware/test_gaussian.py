import numpy as np
import pytest
from amaranth.hdl import unsigned

from harris_fpga import fixedpoint as fx, model
from harris_fpga.gateware.fabric import Fabric
from harris_fpga.gateware.gaussian import Gaussian
from harris_fpga.gateware.square import Square
from harris_fpga.gateware.xy_gradient import XYGradient
from tests.streams import run_unit


def column_payloads(products, size):
    """Per pixel, the column of ``size`` products centred on it, as Square delivers it."""
    r = size // 2
    h, w = products["ixx"].shape
    pad = {k: np.pad(v, ((r, r), (0, 0))) for k, v in products.items()}
    out = []
    for y in range(h):
        for x in range(w):
            value = {k: pad[k][y:y + size, x].tolist() for k in products}
            value["taps"] = {"gray": 0, "ix": 0, "iy": 0}
            out.append({"value": value, "eol": x == w - 1, "eof": x == w - 1 and y == h - 1})
    return out


def product_images():
    rng = np.random.default_rng(5)
    m = fx.SQUARE_MAX
    yield "lower", {k: np.zeros((4, 6), np.int64) for k in ("ixx", "iyy", "ixy")}
    yield "upper", {"ixx": np.full((5, 6), m), "iyy": np.full((5, 6), m),
                    "ixy": np.full((5, 6), -m)}
    yield "upper+", {"ixx": np.full((3, 7), m), "iyy": np.full((3, 7), m),
                     "ixy": np.full((3, 7), m)}
    ix, iy = rng.integers(-1020, 1021, (2, 6, 8))
    yield "intermediate", {"ixx": ix * ix, "iyy": iy * iy, "ixy": ix * iy}


@pytest.mark.parametrize("mask_after", [False, True], ids=["masked_in", "mask_after"])
@pytest.mark.parametrize("size", [3, 5])
@pytest.mark.parametrize("name,products", list(product_images()))
def test_against_model(size, name, products, mask_after):
    layout = Square(XYGradient(rows=size, taps=True).output_layout, rows=size,
                    taps=True).output_layout
    dut = Gaussian(layout, size=size, taps=True,
                   fabric=Fabric(mask_after_window_registers=mask_after))
    payloads = column_payloads(products, size)
    out = run_unit(dut, payloads, len(payloads), stall=0.25)
    h, w = products["ixx"].shape
    for key in ("ixx", "iyy", "ixy"):
        want = model.smooth(products[key], size)
        got = np.array([getattr(o.value, "g" + key[1:]) for o in out]).reshape(h, w)
        np.testing.assert_array_equal(got, want)
        taps = np.array([getattr(o.value.taps, key) for o in out]).reshape(h, w)
        np.testing.assert_array_equal(taps, products[key])
    if name == "upper":          # the centre of a 5×6 frame sees a full window
        assert max(o.value.gxx for o in out) == fx.G_DIAG_MAX


@pytest.mark.parametrize("size, error, message", [
    (7, ValueError, "Gaussian size must be 3 or 5, not 7"),
    ("3", TypeError, "Gaussian size must be an integer, not '3'"),
])
def test_init_wrong_size(size, error, message):
    with pytest.raises(error, match=message):
        Gaussian(Square(XYGradient(rows=7).output_layout, rows=7).output_layout, size=size)


def _square_layout(rows, taps=False):
    return Square(XYGradient(rows=rows, taps=taps).output_layout, rows=rows,
                  taps=taps).output_layout


def test_init_wrong_input_layout():
    with pytest.raises(TypeError, match="Input layout must be a StructLayout"):
        Gaussian(unsigned(8), size=3)
    with pytest.raises(ValueError, match="Input layout field 'ixx' must be"):
        Gaussian(_square_layout(5), size=3)


def test_init_wrong_fabric():
    with pytest.raises(TypeError, match="Fabric must be a Fabric, not None"):
        Gaussian(_square_layout(3), size=3, fabric=None)


def test_init_wrong_taps():
    with pytest.raises(TypeError, match="Taps must be a bool, not 'yes'"):
        Gaussian(_square_layout(3), size=3, taps="yes")
    with pytest.raises(ValueError, match="Input layout field 'taps' must be"):
        Gaussian(_square_layout(3, taps=True), size=3)


def test_properties():
    dut = Gaussian(_square_layout(5, taps=True), size=5, taps=True)
    assert (dut.size, dut.taps) == (5, True)
    assert [name for name, _ in dut.output_layout] == ["gxx", "gyy", "gxy", "taps"]
