"""A meshcat scene of the tele-surgery system: the nHH master and the slave arm side by side, the
trocar, the tissue and the stiff obstacle.

The master is shown through :class:`nhh_pin.viz.Viewer` (which starts and, on :meth:`close`, stops
its meshcat server by PID); the slave is a second Pinocchio ``MeshcatVisualizer`` on the same
server (scene path ``slave``). Scene placement (metres, the slave's world = the scene's frame):
the master's base sits at ``master_offset``, scaled by ``master_scale`` so that both are visible.
"""

from __future__ import annotations

import math

import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np
from pinocchio.visualize import MeshcatVisualizer

from ..viz import Viewer
from .slave import SlaveRobot
from .tissue import SoftTissue, StiffObstacle, TissueScene

TISSUE_COLOR = 0xE06080
TROCAR_COLOR = 0xFF9900


class TeleopViewer:
    """Master and slave in one meshcat scene (see the module docstring)."""

    def __init__(self, device, slave: SlaveRobot, tissue: TissueScene | None = None,
                 master_offset=(0.9, 0.4, 0.05), master_scale: float = 1.5):
        self.device, self.slave = device, slave
        self.master = Viewer(device)
        self.meshcat = self.master.meshcat
        T = tf.translation_matrix(master_offset) @ tf.rotation_matrix(math.pi / 2, [0, 0, 1])
        T[:3, :3] *= master_scale
        self.meshcat["nhh"].set_transform(T)
        self.viz = MeshcatVisualizer(slave.model, slave.visual_model, slave.visual_model)
        self.viz.initViewer(viewer=self.meshcat, open=False)
        self.viz.loadViewerModel(rootNodeName="slave")
        self.show_slave(slave.q0)
        self._draw_trocar()
        if tissue is not None:
            self.draw_tissue(tissue)
        self.master.set_camera(position=(1.25, -0.75, 0.65), target=(0.55, 0.12, 0.3))

    @property
    def url(self) -> str:
        """The viewer's address (127.0.0.1)."""
        return self.master.url

    def close(self) -> None:
        """Stop the meshcat server (by PID)."""
        self.master.close()

    def __enter__(self) -> "TeleopViewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def show_slave(self, q) -> None:
        """Show the slave's joint configuration ``q`` [rad]."""
        self.viz.display(np.asarray(q, dtype=float))

    def show_master(self, q) -> None:
        """Show the master's tree configuration ``q`` (it must close the loops)."""
        self.master.display(q)

    def _draw_trocar(self) -> None:
        c = self.slave.trocar
        ring = np.linspace(0, 2 * math.pi, 49)
        r = 0.015
        pts = np.stack([c[0] + r * np.cos(ring), c[1] + r * np.sin(ring), np.full_like(ring, c[2])])
        self.meshcat["scene/trocar/ring"].set_object(g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(
            color=TROCAR_COLOR, linewidth=4)))
        self.meshcat["scene/trocar/point"].set_object(g.Sphere(0.006), g.MeshLambertMaterial(color=TROCAR_COLOR))
        self.meshcat["scene/trocar/point"].set_transform(tf.translation_matrix(c))

    def draw_tissue(self, tissue: TissueScene, size: float = 0.16, thickness: float = 0.04) -> None:
        """The soft surfaces as slabs (discs of their radius, or ``size`` [m] wide squares for a whole
        plane; top face on the surface) and the stiff obstacles as spheres."""
        for k, c in enumerate(tissue.contacts):
            node = self.meshcat[f"scene/tissue/{k}"]
            if isinstance(c, SoftTissue):
                mat = g.MeshLambertMaterial(color=TISSUE_COLOR, opacity=0.75, transparent=True)
                T = np.eye(4)
                if math.isfinite(c.radius):  # meshcat's cylinders are along y: turn them to z
                    node.set_object(g.Cylinder(thickness, c.radius), mat)
                    T[:3, :3] = _align_z(c.normal) @ tf.rotation_matrix(math.pi / 2, [1, 0, 0])[:3, :3]
                else:
                    node.set_object(g.Box([size, size, thickness]), mat)
                    T[:3, :3] = _align_z(c.normal)
                T[:3, 3] = c.point - c.normal * thickness / 2
                node.set_transform(T)
            elif isinstance(c, StiffObstacle):
                node.set_object(g.Sphere(c.radius), g.MeshLambertMaterial(color=0xF0F0E0))
                node.set_transform(tf.translation_matrix(c.center))

    def export(self, path):
        """Write a self-contained page of the current scene to ``path``."""
        return self.master.export(path)


def _align_z(n: np.ndarray) -> np.ndarray:
    from .slave import minimal_rotation

    return minimal_rotation(np.array([0.0, 0.0, 1.0]), np.asarray(n, dtype=float))
