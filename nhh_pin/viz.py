"""Meshcat scenes of the nHH: the device, its task workspace, wrenches and dexterity.

:class:`Viewer` wraps Pinocchio's ``MeshcatVisualizer`` on the URDF's primitives. It starts its
own meshcat server on 127.0.0.1 (or connects to ``zmq_url``) and, when it started one, stops it
by PID in :meth:`close` (also on ``with`` exit). Scene paths: ``nhh/...`` for the device (from
Pinocchio), ``workspace/cone``, ``workspace/section``, ``workspace/pivot``, ``workspace/points``,
``wrench``, and Pinocchio's frame triads. Lengths in m, the base frame at the pivot O.
Pinocchio's ``MeshcatVisualizer`` does the device, its frames (``displayFrames`` /
``updateFrames``), the background (``setBackgroundColor``) and animations (``play``).
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

import matplotlib
import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from pinocchio.visualize import MeshcatVisualizer

from .closed_chain import frame_id
from .errors import InputError, NhhError
from .model import Device
from .validation import as_vector

__all__ = ["Viewer", "screenshot"]

Array = NDArray[np.float64]


def _align_z(direction: Array) -> Array:
    """A rotation (3, 3) taking +z to ``direction`` (unit)."""
    z = np.array([0.0, 0.0, 1.0])
    d = direction / np.linalg.norm(direction)
    axis = np.cross(z, d)
    s, c = np.linalg.norm(axis), float(z @ d)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return pin.exp3(axis / s * math.atan2(s, c))


class Viewer:
    """A meshcat view of a :class:`~nhh_pin.Device`.

    Parameters
    ----------
    device : Device
        The device to show.
    zmq_url : str, optional
        Connect to this running meshcat server instead of starting one on 127.0.0.1.
    """

    def __init__(self, device: Device, zmq_url: str | None = None) -> None:
        self.device = device
        self.visual_model = pin.buildGeomFromUrdfString(device.model, device.urdf, pin.GeometryType.VISUAL)
        self.meshcat = meshcat.Visualizer(zmq_url=zmq_url)
        window = self.meshcat.window
        self.server_proc = getattr(window, "server_proc", None)
        self.viz = MeshcatVisualizer(device.model, self.visual_model, self.visual_model)
        self.viz.initViewer(viewer=self.meshcat, open=False)
        self.viz.loadViewerModel(rootNodeName="nhh")
        self.q = device.q_home.copy()
        self.display(self.q)
        self.set_camera()

    def set_camera(self, position: Sequence[float] = (0.3, -0.4, 0.42), target: Sequence[float] = (0.0, 0.0, 0.15),
                   grid: bool = False, background: Sequence[float] = (1.0, 1.0, 1.0)) -> None:
        """Point the default camera [m, base frame] at ``target``.

        Hides the floor grid and uses a plain ``background`` (RGB 0..1) by default.
        """
        # meshcat's camera lives in a y-up frame ("rotated"): (x, y, z)_base -> (x, z, -y)
        # the orbit camera looks at the scene origin: shift the whole scene so that ``target`` sits there
        rel = np.asarray(position, float) - np.asarray(target, float)
        self.meshcat.set_transform(tf.translation_matrix(-np.asarray(target, float)))
        self.meshcat["/Cameras/default/rotated/<object>"].set_property("position", [rel[0], rel[2], -rel[1]])
        self.meshcat["/Grid"].set_property("visible", grid)
        self.meshcat["/Axes"].set_property("visible", False)
        self.viz.setBackgroundColor(col_top=list(background))

    # ------------------------------------------------------------------ lifecycle
    @property
    def url(self) -> str:
        """The web address of the viewer (http://127.0.0.1:PORT/static/)."""
        return self.meshcat.url()

    def close(self) -> None:
        """Stop the meshcat server this viewer started (by PID) and drop the connection."""
        proc, self.server_proc = self.server_proc, None
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ device
    def display(self, q: ArrayLike) -> None:
        """Show the tree configuration ``q`` (it must satisfy the closures)."""
        self.q = self.device.check_q(q)
        self.viz.display(self.q)

    def show_pose(self, psi: float, theta: float, phi: float, T: float) -> Array:
        """Show the task pose (through ``ik``) and return its ``q``."""
        q = self.device.ik(psi, theta, phi, T)
        self.display(q)
        return q

    def animate_poses(self, poses: Iterable[Sequence[float]], dt: float = 0.02) -> None:
        """Play task poses ``(psi, theta, phi, T)`` at ``dt`` [s] per pose (through ``ik``)."""
        self.play([self.device.ik(*pose) for pose in poses], dt)

    def animate_actuated(self, qa_sequence: Iterable[Array], dt: float = 0.02) -> None:
        """Play actuated values ``(theta1, theta2, theta3, T)`` (through warm-started ``fk``)."""
        qs, q = [], self.q
        for qa in qa_sequence:
            q = self.device.fk(qa, q)
            qs.append(q)
        self.play(qs, dt)

    def play(self, qs: Sequence[Array], dt: float = 0.02) -> None:
        """Play configurations ``qs`` at ``dt`` [s] each (Pinocchio's ``MeshcatVisualizer.play``)."""
        if len(qs):
            self.viz.play(list(qs), dt)
            self.q = np.array(qs[-1], dtype=float)

    # ------------------------------------------------------------------ workspace
    def draw_workspace(self, opacity: float = 0.18, section_lift: float = 0.0) -> None:
        """The task cone (to the end of the stroke), its section by the 3-RRR plane, the pivot.

        ``section_lift`` [m]: draw the section circle that far above the plane (so that the
        platform disc, which lies in it, does not hide the circle).
        """
        d = self.device.design
        height = d.stroke_range[1]
        radius = height * math.tan(d.cone_half_angle)
        # meshcat's cylinder is along y with radiusTop/radiusBottom: a cone with its apex at O
        cone = g.Cylinder(height, radiusTop=radius, radiusBottom=0.0)
        pose = tf.rotation_matrix(math.pi / 2, [1, 0, 0])
        pose[:3, 3] = [0, 0, height / 2]
        self.meshcat["workspace/cone"].set_object(cone, g.MeshLambertMaterial(color=0x3399ff, opacity=opacity,
                                                                             transparent=True))
        self.meshcat["workspace/cone"].set_transform(pose)
        t = np.linspace(0, 2 * math.pi, 97)
        r = d.section_radius
        pts = np.stack([r * np.cos(t), r * np.sin(t), np.full_like(t, d.H + section_lift)])
        self.meshcat["workspace/section"].set_object(g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=0xff2222,
                                                                                                         linewidth=3)))
        self.meshcat["workspace/pivot"].set_object(g.Sphere(0.008), g.MeshLambertMaterial(color=0x111111))

    def draw_points(self, points: Array, values: Array, vmax: float = 1.0, size: float = 0.006) -> None:
        """Workspace points (N, 3) [m] coloured by ``values`` (e.g. dexterity), blue 0 -> yellow ``vmax``; ``size`` [m]."""
        points = np.asarray(points, dtype=float)
        values = np.asarray(values, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or values.shape != (points.shape[0],):
            raise InputError(f"points (N, 3) and values (N,) expected, got {points.shape} and {values.shape}")
        colors = matplotlib.colormaps["viridis"](np.clip(values / vmax, 0, 1))[:, :3].T
        self.meshcat["workspace/points"].set_object(g.PointsGeometry(points.T, color=colors),
                                                    g.PointsMaterial(size=size))

    def draw_wrench(self, F: ArrayLike, q: ArrayLike | None = None, scale: float = 0.01) -> None:
        """Draw the wrench ``F`` (6,) at the handle.

        An arrow for the force part [N] (``scale`` m per N); the moment about the shaft, if any,
        as a thinner arrow along it (``scale`` m per 0.01 N m).
        """
        F = as_vector(F, 6, "F")
        q = self.q if q is None else self.device.check_q(q)
        M = self.device.frame_placement(q, "handle", check_closure=False)
        self._arrow("wrench/force", M.translation, F[:3] * scale, 0x22aa22)
        s = M.rotation[:, 2]
        self._arrow("wrench/torque", M.translation, s * float(F[3:] @ s) * scale * 100, 0xaa22aa, radius=0.002)

    def _arrow(self, path: str, origin: Array, vector: Array, color: int, radius: float = 0.003) -> None:
        length = float(np.linalg.norm(vector))
        node = self.meshcat[path]
        if length < 1e-9:
            node.delete()
            return
        mat = g.MeshLambertMaterial(color=color)
        shaft = max(length - 4 * radius, 1e-6)
        R = _align_z(vector)
        # cylinders are along y in meshcat: turn them to z first
        to_z = tf.rotation_matrix(math.pi / 2, [1, 0, 0])
        for name, geom, offset in (("shaft", g.Cylinder(shaft, radius), shaft / 2),
                                   ("head", g.Cylinder(4 * radius, radiusTop=0.0, radiusBottom=2.5 * radius),
                                    shaft + 2 * radius)):
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = origin + R[:, 2] * offset
            node[name].set_object(geom, mat)
            node[name].set_transform(T @ to_z)

    def set_opacity(self, geometry: str, opacity: float) -> None:
        """Make the visual ``geometry`` (a name of the URDF's visuals, e.g. ``platform_link_0``) see-through.

        ``opacity`` in [0, 1] (1: opaque).
        """
        objects = {o.name: o for o in self.visual_model.geometryObjects}
        if geometry not in objects:
            raise InputError(f"geometry: expected one of {sorted(objects)}, got {geometry!r}")
        if not 0.0 <= opacity <= 1.0:
            raise InputError(f"opacity: expected a number in [0, 1], got {opacity!r}")
        obj = objects[geometry]
        rgba = np.array(obj.meshColor, dtype=float)
        rgba[3] = opacity
        self.viz.loadViewerGeometryObject(obj, pin.GeometryType.VISUAL, color=rgba)  # reloaded with a transparent material
        self.display(self.q)

    def show_frames(self, names: Sequence[str] = ("cor", "platform", "handle"), visible: bool = True,
                    length: float = 0.04) -> None:
        """Show (or hide) Pinocchio's triads at the named frames (``displayFrames``), ``length`` [m]."""
        ids = [frame_id(self.device.model, n) for n in names]
        self.viz.displayFrames(visible, frame_ids=ids, axis_length=length, axis_width=3)
        if visible:
            self.viz.display(self.q)
            self.viz.updateFrames()

    # ------------------------------------------------------------------ export
    def static_html(self, controls: bool = True) -> str:
        """A self-contained HTML page of the current scene (needs the live server).

        ``controls=False`` hides meshcat's control panel (its "Open Controls" bar), e.g. for a picture.
        """
        html = self.meshcat.static_html()
        if not controls:
            html = html.replace("</head>", f"{_HIDE_CONTROLS}</head>", 1) if "</head>" in html else _HIDE_CONTROLS + html
        return html

    def export(self, path: str | Path, controls: bool = True) -> Path:
        """Write :meth:`static_html` to ``path`` (``controls``: keep meshcat's control panel)."""
        p = Path(path)
        p.write_text(self.static_html(controls))
        return p


#: CSS that hides meshcat's control panel (dat.GUI) in an exported page.
_HIDE_CONTROLS = "<style>.dg.main, .dg.ac { display: none !important; }</style>"


def screenshot(html: str | Path, png: str | Path, size: tuple[int, int] = (900, 700), timeout: float = 90.0,
               chromium: str | None = None) -> Path:
    """Render an exported page to PNG with headless Chromium (software WebGL).

    The browser and its helper processes are stopped by PID.

    Raises
    ------
    NhhError
        Chromium is missing or fails.
    """
    exe = chromium or shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if exe is None:
        raise NhhError("no Chromium found (Debian: apt-get install chromium)")
    png = Path(png).resolve()
    with tempfile.TemporaryDirectory() as profile:
        args = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                "--enable-unsafe-swiftshader", "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--disable-quic", "--no-first-run", "--disable-breakpad", "--disable-crash-reporter",
                f"--user-data-dir={profile}",
                "--virtual-time-budget=8000", "--hide-scrollbars", f"--window-size={size[0]},{size[1]}",
                f"--screenshot={png}", Path(html).resolve().as_uri()]
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        try:
            _, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid)
            proc.wait()
            raise NhhError(f"Chromium did not finish within {timeout} s") from None
        _kill_group(proc.pid)  # Chromium's helper processes share its session: stop them too
    if not png.is_file():
        raise NhhError(f"Chromium wrote no screenshot: {err.decode(errors='replace')[-500:]}")
    return png


def _kill_group(pid: int) -> None:
    """SIGKILL the process group ``pid`` leads (a browser and its helpers), if any is left."""
    try:
        os.killpg(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
