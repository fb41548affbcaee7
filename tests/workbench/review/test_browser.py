"""The review in a real headless browser: Debian's chromium driven by Playwright.

The static interactive page is opened from disk and its vtk.js canvas must be drawn; the
review app is served, a bond is rejected with a click, and reviews.csv must get the row.
"""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.workbench.review.conftest import FRAMES, SIZE
from workbench.review.decisions import read_decisions

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
]  # fmt: skip
ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    assert CHROMIUM.is_file(), "Debian's chromium is missing: .ci/run installs it"
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield browser
        browser.close()


def _drawn_share(png: bytes, tmp_path: Path) -> float:
    path = tmp_path / "shot.png"
    path.write_bytes(png)
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("RGB")).astype(int)
    return float((np.abs(pixels - 255).max(axis=2) > 30).mean())


def test_the_static_interactive_page_draws_its_canvas_from_disk(browser, reviewed, tmp_path):
    out, _ = reviewed
    page = browser.new_page(viewport={"width": 900, "height": 700})
    page.goto((out / "bonds" / "b0001" / "scene.html").as_uri())
    canvas = page.wait_for_selector("canvas", timeout=60_000)
    deadline = time.monotonic() + 60
    share = 0.0
    while time.monotonic() < deadline and share < 0.005:  # the scene appears once vtk.js ran
        share = _drawn_share(canvas.screenshot(), tmp_path)
        time.sleep(0.5)
    assert share >= 0.005, "the vtk.js canvas stayed blank"
    page.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, process: subprocess.Popen, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"the review app exited with {process.returncode}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.3)
    raise AssertionError(f"the review app did not listen on {port} within {seconds} s")


def test_rejecting_a_bond_in_the_app_appends_it_to_reviews_csv(
    browser, reviewed, results, tmp_path
):
    out, _ = reviewed
    _, detect = results
    port = _free_port()
    env = {**os.environ, "VTK_DEFAULT_OPENGL_WINDOW": "vtkEGLRenderWindow", "PYTHONPATH": str(ROOT)}
    command = [
        sys.executable, "-m", "workbench", "review", str(detect), "--out", str(out),
        "--width-px", str(SIZE[0]), "--gif-frames", str(FRAMES), "--overlay-px", "600",
        "--serve", "--port", str(port),
        "--reviewer", "tester",
    ]  # fmt: skip
    log = (tmp_path / "app.log").open("w")
    server = subprocess.Popen(command, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        _wait_for_port(port, server, 180)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(f"http://127.0.0.1:{port}/index.html")
        view = page.wait_for_selector("#scene img", state="attached", timeout=60_000)
        page.wait_for_function(
            "img => img.complete && img.naturalWidth > 0", arg=view, timeout=60_000
        )
        page.fill("#reason", "primary point on the bond")
        page.click("#reject")
        page.wait_for_selector("#status:has-text('saved: reject')", timeout=30_000)
        rows = read_decisions(out / "reviews.csv")
        assert [(r.bond_id, r.decision, r.reviewer, r.reason) for r in rows][-1] == (
            "b0001",
            "reject",
            "tester",
            "primary point on the bond",
        )
        assert "reject (tester)" in (out / "index.html").read_text(encoding="utf-8")
        page.close()
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()
