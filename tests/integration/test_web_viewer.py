"""`swarm dashboard --serve-web` during a run, loaded by a real browser (Debian's headless
Chromium through chromedriver): the page is the rerun viewer and it draws every robot.

Chromium renders the viewer through software WebGL (SwiftShader), so the data takes tens of
seconds to appear; the test keeps the page open while the 5-robot circle runs and a little after.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dashboards.rerun_view import robot_color
from swarm.app.launcher import free_tcp_port
from tests.integration.procs import ENV, Proc, endpoint, processes

pytestmark = pytest.mark.timeout(300)

CHROMIUM = shutil.which("chromium")
CHROMEDRIVER = shutil.which("chromedriver")
# Where the screenshot is also copied (the README's picture comes from here).
SCREENSHOT_DIR = os.environ.get("SAFESWARM_SCREENSHOT_DIR")
# Counted in the 2-D world view only (the left half of the default blueprint; the time series on
# the right share the colours). There a robot's goal marker and label show ~40 px of its colour
# and its disc drawn to scale (r = 0.15 m, ~36 px across, shaded, with heading and label on top)
# ~200 px more: 150 px means the robot itself has arrived on screen, not only its goal.
WORLD_VIEW_WIDTH_SHARE = 0.55
MIN_ROBOT_PIXELS = 150
COLOUR_TOLERANCE = 30  # sum of |ΔR|+|ΔG|+|ΔB|: anti-aliasing and the software rasterizer


def _browser() -> object:
    selenium = pytest.importorskip("selenium")
    del selenium
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = str(CHROMIUM)
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",  # software WebGL; never --enable-unsafe-webgpu
        "--window-size=1600,1000",
    ):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)


def robot_pixels(png: Path, n: int) -> list[int]:
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB")).astype(np.int32)
    img = img[:, : int(img.shape[1] * WORLD_VIEW_WIDTH_SHARE)]
    return [
        int((np.abs(img - np.array(robot_color(i))).sum(axis=2) < COLOUR_TOLERANCE).sum())
        for i in range(n)
    ]


@pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="needs Debian's chromium and chromium-driver (.ci/run installs them)",
)
def test_web_viewer_loads_and_draws_every_robot(tmp_path: Path) -> None:
    ep = endpoint()
    web_port, grpc_port = free_tcp_port(), free_tcp_port()
    with processes(tmp_path) as procs:
        procs.append(Proc("router", ["-m", "swarm", "router", "--listen", ep], tmp_path))
        dash = Proc(
            "dashboard",
            [
                "-m",
                "dashboards",
                "--scenario",
                "circle",
                "--connect",
                ep,
                "--serve-web",
                "--web-port",
                str(web_port),
                "--grpc-port",
                str(grpc_port),
            ],
            tmp_path,
        )
        procs.append(dash)
        dash.wait_log("?url=", timeout_s=60)
        match = re.search(r"(http://\S+\?url=\S+)", dash.log())
        assert match, dash.log()
        url = match.group(1)
        assert url.startswith(f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp")

        run = subprocess.Popen(
            [
                *(sys.executable, "-m", "swarm", "run", "circle", "--connect", ep),
                *("--quiet", "--out", str(tmp_path / "run")),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=ENV,
        )
        driver = _browser()
        try:
            driver.get(url)  # type: ignore[attr-defined]
            assert driver.title == "Rerun Viewer"  # type: ignore[attr-defined]
            shot = tmp_path / "dashboard.png"
            counts: list[int] = []
            deadline = time.monotonic() + 120.0
            while time.monotonic() < deadline:
                time.sleep(5.0)  # a poll, not a wait for a set time: screenshots are slow
                driver.save_screenshot(str(shot))  # type: ignore[attr-defined]
                counts = robot_pixels(shot, 5)
                if min(counts) >= MIN_ROBOT_PIXELS and run.poll() is not None:
                    break
            # The viewer sizes its canvas to the window once its WebAssembly has started.
            canvas = driver.execute_script(  # type: ignore[attr-defined]
                "const c = document.querySelector('canvas');return c ? [c.width, c.height] : null;"
            )
        finally:
            driver.quit()  # type: ignore[attr-defined]
        out, _ = run.communicate(timeout=120)
        assert run.returncode == 0, out.decode(errors="replace")[-3000:]
        print(f"screenshot {shot}, pixels per robot colour {counts}")
        assert min(counts) >= MIN_ROBOT_PIXELS, counts
        assert canvas is not None and canvas[0] > 800 and canvas[1] > 500, canvas
        if SCREENSHOT_DIR:
            shutil.copy(shot, Path(SCREENSHOT_DIR) / "dashboard_web.png")
        assert "dashboard: open" in dash.log()
