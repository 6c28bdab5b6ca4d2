"""A meshcat scene of the tele-surgery system: the nHH master and the slave arm side by side, the trocar and the tissue.

The master is shown by a viewer of the device (:class:`nhh_pin.viz.Viewer`, built by the caller,
which starts and, on ``close``, stops its meshcat server by PID); the slave is a second Pinocchio
``MeshcatVisualizer`` on the same server (scene path ``slave``). Scene placement (metres, the
slave's world = the scene's frame): the master's base sits at ``master_offset``, scaled by
``master_scale`` so that both are visible. meshcat is imported when a scene is built (the
optional ``viz`` extra).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from .slave import SlaveRobot, minimal_rotation
from .tissue import SoftTissue, StiffObstacle, TissueScene

__all__ = ["MasterView", "TeleopViewer"]

TISSUE_COLOR = 0xE06080
TROCAR_COLOR = 0xFF9900


class MasterView(Protocol):
    """What the scene needs of the master's viewer (:class:`nhh_pin.viz.Viewer` provides it)."""

    meshcat: Any

    @property
    def url(self) -> str:
        """The viewer's address."""
        ...

    def display(self, q: ArrayLike) -> None:
        """Show the master's tree configuration ``q``."""
        ...

    def set_camera(self, position: Sequence[float] = ..., target: Sequence[float] = ..., grid: bool = ...,
                   background: Sequence[float] = ...) -> None:
        """Point the camera [m] at ``target``."""
        ...

    def export(self, path: str | Path) -> Path:
        """Write a self-contained page of the scene."""
        ...

    def close(self) -> None:
        """Stop the viewer's server."""
        ...


class TeleopViewer:
    """Master and slave in one meshcat scene (module docstring).

    Parameters
    ----------
    master : MasterView
        The master's viewer (a :class:`nhh_pin.viz.Viewer` of the nHH); this scene owns it from now on
        (:meth:`close` closes it).
    slave : SlaveRobot
        The slave arm.
    tissue : TissueScene, optional
        Drawn as slabs and spheres.
    master_offset : sequence of float
        Where the master's base sits in the scene [m].
    master_scale : float
        Scale of the master's drawing.
    """

    def __init__(self, master: MasterView, slave: SlaveRobot, tissue: TissueScene | None = None,
                 master_offset: Sequence[float] = (0.9, 0.4, 0.05), master_scale: float = 1.5) -> None:
        import meshcat.transformations as tf  # the optional viz extra
        from pinocchio.visualize import MeshcatVisualizer

        self.slave = slave
        self.master = master
        self.meshcat = master.meshcat
        try:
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
        except BaseException:
            master.close()  # the scene owns the master's server: never leave it running
            raise

    @property
    def url(self) -> str:
        """The viewer's address (127.0.0.1)."""
        return self.master.url

    def close(self) -> None:
        """Stop the meshcat server (the master viewer's, by PID)."""
        self.master.close()

    def __enter__(self) -> TeleopViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def show_slave(self, q: ArrayLike) -> None:
        """Show the slave's joint configuration ``q`` [rad]."""
        self.viz.display(np.asarray(q, dtype=float))

    def show_master(self, q: ArrayLike) -> None:
        """Show the master's tree configuration ``q`` (it must close the loops)."""
        self.master.display(q)

    def _draw_trocar(self) -> None:
        import meshcat.geometry as g
        import meshcat.transformations as tf

        c = self.slave.trocar
        ring = np.linspace(0, 2 * math.pi, 49)
        r = 0.015
        pts = np.stack([c[0] + r * np.cos(ring), c[1] + r * np.sin(ring), np.full_like(ring, c[2])])
        self.meshcat["scene/trocar/ring"].set_object(g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(
            color=TROCAR_COLOR, linewidth=4)))
        self.meshcat["scene/trocar/point"].set_object(g.Sphere(0.006), g.MeshLambertMaterial(color=TROCAR_COLOR))
        self.meshcat["scene/trocar/point"].set_transform(tf.translation_matrix(c))

    def draw_tissue(self, tissue: TissueScene, size: float = 0.16, thickness: float = 0.04) -> None:
        """Draw the soft surfaces as slabs and the stiff obstacles as spheres.

        A slab is a disc of the surface's radius, or a ``size`` [m] wide square for a whole plane,
        ``thickness`` [m] thick, its top face on the surface.
        """
        import meshcat.geometry as g
        import meshcat.transformations as tf

        z = np.array([0.0, 0.0, 1.0])
        for k, c in enumerate(tissue.contacts):
            node = self.meshcat[f"scene/tissue/{k}"]
            if isinstance(c, SoftTissue):
                mat = g.MeshLambertMaterial(color=TISSUE_COLOR, opacity=0.75, transparent=True)
                T = np.eye(4)
                if math.isfinite(c.radius):  # meshcat's cylinders are along y: turn them to z
                    node.set_object(g.Cylinder(thickness, c.radius), mat)
                    T[:3, :3] = minimal_rotation(z, c.normal) @ tf.rotation_matrix(math.pi / 2, [1, 0, 0])[:3, :3]
                else:
                    node.set_object(g.Box([size, size, thickness]), mat)
                    T[:3, :3] = minimal_rotation(z, c.normal)
                T[:3, 3] = c.point - c.normal * thickness / 2
                node.set_transform(T)
            elif isinstance(c, StiffObstacle):
                node.set_object(g.Sphere(c.radius), g.MeshLambertMaterial(color=0xF0F0E0))
                node.set_transform(tf.translation_matrix(c.center))

    def export(self, path: str | Path) -> Path:
        """Write a self-contained page of the current scene to ``path``."""
        return self.master.export(path)
