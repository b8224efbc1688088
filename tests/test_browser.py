"""The standalone Meshcat page in a real browser (issue 6): headless Debian chromium renders
``write_html``'s page with software WebGL, and the screenshot must show the object (orange) and
the hand (violet) in the image centre. Chromium is installed by ``.ci/install_chromium.sh``
(called from ``.ci/run``); when it is still missing, this test tries that script once, and skips
with the reason only when chromium cannot be installed."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

import drake_grasp as dg
from drake_grasp import viewer as vw

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--window-size=1280,800",
    "--virtual-time-budget=10000",
)


def find_chromium() -> tuple[str | None, str]:
    """The chromium executable (installing it with the CI script when missing) and, when there
    is none, why."""
    for name in ("chromium", "chromium-browser"):
        if shutil.which(name):
            return shutil.which(name), ""
    script = REPO / ".ci" / "install_chromium.sh"
    log = ""
    if script.exists():
        run = subprocess.run(
            ["bash", str(script)], capture_output=True, text=True, timeout=600, check=False
        )
        log = (run.stdout + run.stderr).strip()
        for name in ("chromium", "chromium-browser"):
            if shutil.which(name):
                return shutil.which(name), ""
    return None, f"chromium is not installed and could not be installed ({log or 'no script'})"


def screenshot(chromium: str, page: Path, png: Path) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run(
            [
                chromium,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                f"--screenshot={png}",
                page.resolve().as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
            env={**os.environ, "HOME": profile},
        )


def colour_masks(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of the object's orange and of the hand's violet, under any shading."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    orange = (r > 120) & (r - g > 40) & (g - b > 25)
    violet = (b - g > 50) & (r - g > 25) & (b > 90)
    return orange, violet


def test_static_page_renders_object_and_hand(tmp_path: Path) -> None:
    chromium, reason = find_chromium()
    if chromium is None:
        print(f"SKIP: {reason}")
        pytest.skip(reason)
    from PIL import Image

    result = dg.GraspPlanner(dg.bundled_hand("three_finger_hand")).plan(
        dg.bundled_object("mug"), n_fingers=3, num_grasps=1
    )
    assert result.grasps, result.refinement.message
    page = vw.write_html(result, tmp_path / "view.html")
    png = tmp_path / "view.png"
    run = screenshot(chromium, page, png)
    assert png.exists(), f"no screenshot: {run.returncode} {run.stderr[-2000:]}"
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape == (800, 1280, 3)
    assert image.std() > 20, "the screenshot is uniform"
    centre = image[200:600, 320:960]
    orange, violet = colour_masks(centre)
    assert orange.mean() > 0.02, f"object barely drawn: {orange.mean():.3%} orange pixels"
    assert violet.mean() > 0.02, f"hand barely drawn: {violet.mean():.3%} violet pixels"
    # The colours are the viewer's own, not something the page's background happens to have.
    background = image[:40, :200]
    assert not colour_masks(background)[0].any() and not colour_masks(background)[1].any()
