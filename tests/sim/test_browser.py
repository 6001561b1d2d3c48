"""``--viewer web`` renders the dashboard in a real browser (headless Chromium, software GL).

Without a GPU the web viewer (WebAssembly) takes 10–25 s to start and then replays the
recorded updates at a few frames per second, so one screenshot at a fixed time is either too
early or needlessly late. The test drives Chromium over its DevTools pipe instead and takes a
screenshot every few seconds until the stage panels are drawn.
"""

import base64
import fcntl
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import Image

from harris_fpga.image import default_image_path, load_gray

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
WINDOW = (1600, 1000)
POLL_S = 3
TIMEOUT_S = 240


def find_browser():
    """The Chromium executable, or None."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Chromium:
    """Headless Chromium driven over the DevTools protocol on a pipe (no extra packages).

    With ``--remote-debugging-pipe`` Chromium reads commands from fd 3 and writes replies to
    fd 4, each a JSON message ended by a NUL byte.
    """

    def __init__(self, browser):
        to_chrome, self._send = os.pipe()
        self._recv, from_chrome = os.pipe()
        command = [browser, "--headless", "--no-sandbox", "--use-angle=swiftshader",
                   "--enable-unsafe-swiftshader", "--hide-scrollbars", "--mute-audio",
                   f"--window-size={WINDOW[0]},{WINDOW[1]}", "--remote-debugging-pipe",
                   "about:blank"]

        def onto_3_and_4():
            # In the child, before exec: park both ends above 9 first so that moving one onto
            # fd 3 or 4 cannot clobber the other. Only the dup2 copies survive exec; every
            # other descriptor is close-on-exec (PEP 446).
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (to_chrome, from_chrome)]
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        self._proc = subprocess.Popen(command, preexec_fn=onto_3_and_4, close_fds=False,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_chrome)
        os.close(from_chrome)
        self._buffer = b""
        self._id = 0

    def call(self, method, session=None, **params):
        """Send one command and wait for its reply (events in between are dropped)."""
        self._id += 1
        message = dict(id=self._id, method=method, params=params)
        if session:
            message["sessionId"] = session
        os.write(self._send, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in self._buffer:
                chunk = os.read(self._recv, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"the browser closed its pipe during {method}")
                self._buffer += chunk
            line, self._buffer = self._buffer.split(b"\0", 1)
            reply = json.loads(line)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]

    def open(self, url):
        """Open ``url`` in a new tab; returns the tab's session id."""
        target = self.call("Target.createTarget", url=url)["targetId"]
        return self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]

    def screenshot(self, session):
        """The tab's current rendering as PNG bytes."""
        return base64.b64decode(self.call("Page.captureScreenshot", session, format="png")["data"])

    def close(self):
        os.close(self._send)
        os.close(self._recv)
        self._proc.terminate()
        self._proc.wait(timeout=30)


def panel_stats(png):
    """Distinct colours of the page, and the share of strongly coloured pixels in the grid."""
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = rgb.shape
    grid = rgb[h // 20:h - h // 20, int(w * 0.32):]
    colourful = (grid.max(axis=2) - grid.min(axis=2)) > 60
    return len(np.unique(rgb.reshape(-1, 3), axis=0)), float(colourful.mean())


def drawn(colours, colourful):
    """Whether a screenshot shows the false-colour stage panels.

    The "Loading Application Bundle…" page is a flat background with a line of text, a few
    hundred colours and nothing saturated; panels still waiting for their images are grey.
    With every panel drawn, about 14 % of the grid is saturated (the gray, gradient and score
    panels are mostly pale), so 8 % means several false-colour panels are showing.
    """
    return colours > 3000 and colourful > 0.08


def capture_dashboard(browser, url, *, timeout=TIMEOUT_S):
    """Screenshot ``url`` every few seconds until the stage panels are drawn.

    Returns
    -------
    bytes
        The last screenshot (PNG), drawn or not once ``timeout`` is reached.
    """
    chromium = Chromium(browser)
    try:
        session = chromium.open(url)
        deadline = time.monotonic() + timeout
        while True:
            time.sleep(POLL_S)
            png = chromium.screenshot(session)
            if drawn(*panel_stats(png)) or time.monotonic() > deadline:
                return png
    finally:
        chromium.close()


def serve_dashboard(image, out, *, serve_seconds=300):
    """Start ``--viewer web`` on ``image``; return the process and the URL it prints."""
    args = [sys.executable, "-m", "harris_fpga.sim", *([str(image)] if image else []),
            "--viewer", "web", "--web-port", str(_free_port()), "--grpc-port",
            str(_free_port()), "--serve-seconds", str(serve_seconds), "--out", str(out)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    for line in proc.stdout:
        if line.startswith("Serving the dashboard at "):
            return proc, line.split()[4].rstrip(";")
    proc.wait()
    raise AssertionError(f"the dashboard did not start (exit status {proc.returncode})")


def stop(proc):
    """Stop the serving CLI with SIGTERM; returns its exit status.

    Not SIGINT: a shell starts background jobs with SIGINT ignored, and the test must stop its
    dashboard wherever it runs.
    """
    proc.send_signal(signal.SIGTERM)
    return proc.wait(timeout=30)


@pytest.mark.slow
def test_web_viewer_shows_the_stages(tmp_path):
    browser = find_browser()
    if browser is None:
        # CI installs Chromium (.ci/run), so there a missing browser is a failure.
        missing = f"no headless browser installed (looked for {', '.join(BROWSERS)})"
        if os.environ.get("CI"):
            pytest.fail(missing)
        pytest.skip(missing)
    image = tmp_path / "crop.png"
    Image.fromarray(load_gray(default_image_path())[20:68, 100:164]).save(image)
    proc, url = serve_dashboard(image, tmp_path / "out")
    try:
        assert url.startswith("http://127.0.0.1:") and "url=rerun%2Bhttp" in url
        png = capture_dashboard(browser, url + "&renderer=webgl")
    finally:
        status = stop(proc)
    (tmp_path / "dashboard.png").write_bytes(png)
    colours, colourful = panel_stats(png)
    assert drawn(colours, colourful), (
        f"{colours} colours, {colourful:.1%} of the stage grid coloured: the viewer did not "
        f"draw the stages ({tmp_path / 'dashboard.png'})")
    assert status == 0
