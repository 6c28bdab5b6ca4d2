"""Visual checks in a real browser: meshcat scenes exported to static HTML and rendered by
headless Chromium (software WebGL)."""

import math
import shutil

import numpy as np
import pytest
from matplotlib.image import imread

from nhh_pin.viz import Viewer, screenshot

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed (Debian: apt-get install chromium; "
                                                          ".ci/run installs it)")


def _red_mask(img):
    rgb = img[25:, :, :3]  # below meshcat's "Open Controls" bar
    return (rgb[..., 0] > 0.6) & (rgb[..., 1] < 0.3) & (rgb[..., 2] < 0.3)  # the handle is red


def test_two_poses_render_and_differ(device, tmp_path):
    viewer = Viewer(device)
    server = viewer.server_proc
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        viewer.draw_workspace()
        viewer.show_pose(math.radians(90), math.radians(22), 0.0, 0.33)
        viewer.export(tmp_path / "a.html")
        viewer.show_pose(math.radians(270), math.radians(22), 0.0, 0.33)
        viewer.draw_wrench([3.0, 0, 0, 0, 0, 0])
        viewer.export(tmp_path / "b.html")
    finally:
        viewer.close()
    assert server is None or server.poll() is not None  # the meshcat server is stopped
    imgs = [imread(screenshot(tmp_path / f"{k}.html", tmp_path / f"{k}.png")) for k in "ab"]
    for img in imgs:
        rgb = img[25:, :, :3]
        not_background = np.any(rgb < 0.95, axis=-1)
        assert not_background.mean() > 0.02, "blank page"
        assert np.ptp(rgb) > 0.5
        assert _red_mask(img).sum() > 100, "the handle is not on the picture"
    ya, xa = np.argwhere(_red_mask(imgs[0])).mean(axis=0)
    yb, xb = np.argwhere(_red_mask(imgs[1])).mean(axis=0)
    assert math.hypot(xa - xb, ya - yb) > 20, "the handle did not move between the poses"
    diff = np.abs(imgs[0][25:, :, :3] - imgs[1][25:, :, :3]).max(axis=-1) > 0.2
    assert diff.sum() > 500
