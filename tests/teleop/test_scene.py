"""The tele-surgery scene in a real browser: master and slave side by side, the trocar, the tissue;
exported to static HTML and rendered by headless Chromium (software WebGL)."""

import shutil

import numpy as np
import pytest
from matplotlib.image import imread

from nhh_pin.teleop.scene import TeleopViewer
from nhh_pin.teleop.slave import SlaveRobot
from nhh_pin.teleop.tissue import SoftTissue, StiffObstacle, TissueScene
from nhh_pin.viz import Viewer, screenshot

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed (Debian: apt-get install chromium)")


def _masks(img):
    rgb = img[25:, :, :3]  # below meshcat's "Open Controls" bar
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return {
        "handle": (r > 0.6) & (g < 0.3) & (b < 0.3),  # the master's red handle
        "instrument": (g > 0.4) & (r < 0.3) & (b < 0.35),  # the green shaft
        "tissue": (r > 0.75) & (g > 0.3) & (g < 0.6) & (b > 0.4) & (b < 0.7),  # pink
    }


def test_master_and_slave_side_by_side(master, tmp_path):
    slave = SlaveRobot("panda")
    tissue = TissueScene([SoftTissue(point=slave.trocar + [0, 0, -0.11], radius=0.03),
                          StiffObstacle(center=slave.trocar + [0.03, 0, -0.135])])
    viewer = Viewer(master)
    server = viewer.server_proc
    view = TeleopViewer(viewer, slave, tissue)
    try:
        assert view.url.startswith("http://127.0.0.1:")
        view.show_master(master.ik(0.5, 0.3, 0.0, 0.30))
        view.export(tmp_path / "a.html")
        q = slave.q0.copy()
        q[0] += 0.25  # swing the arm about its base: the instrument leaves its place on the picture
        view.show_slave(q)
        view.export(tmp_path / "b.html")
    finally:
        view.close()
    assert server is None or server.poll() is not None  # the meshcat server is stopped
    imgs = [imread(screenshot(tmp_path / f"{k}.html", tmp_path / f"{k}.png")) for k in "ab"]
    for img in imgs:
        m = _masks(img)
        assert np.any(img[25:, :, :3] < 0.95, axis=-1).mean() > 0.02, "blank page"
        assert m["handle"].sum() > 100, "the master's handle is not on the picture"
        assert m["instrument"].sum() > 30, "the instrument is not on the picture"
        assert m["tissue"].sum() > 200, "the tissue is not on the picture"
        # side by side: the master's handle and the slave's instrument are apart on the picture
        yh, xh = np.argwhere(m["handle"]).mean(axis=0)
        yi, xi = np.argwhere(m["instrument"]).mean(axis=0)
        assert abs(xh - xi) > 100
    xa = np.argwhere(_masks(imgs[0])["instrument"])[:, 1].mean()
    xb = np.argwhere(_masks(imgs[1])["instrument"])[:, 1].mean()
    assert abs(xa - xb) > 10, "the instrument did not move with the slave's joints"
