"""Simulation of the whole bilateral chain at 1 kHz.

The nHH in its constrained dynamics in the hand of a simulated surgeon, its haptic loop (fed by
the encoders and the master's IMU), the mapping and clutch, the delayed channels, the slave's RCM
IK and joint servo, and the tissue at the instrument tip.

One cycle (``dt``), in order: the master's haptic loop reads the encoders and the IMU's shaft
orientation and renders the last received tip force (position-force architecture, through
:class:`~nhh_pin.teleop.master.TeleopFeedback` and the passivity controller); the passivity
observer books the rendered wrench; the mapping turns the master pose into a slave target (held
while the clutch is pressed or the master's loop is not in normal operation, re-indexed when they
end); the target crosses the master-to-slave delay line; the slave IK computes a joint velocity on
its commanded configuration, integrated into the joint command; the first-order servo moves the
joints; the tissue force at the actual tip crosses the slave-to-master delay line. The hand's
wrench and the motor torques then drive the master's dynamics over the cycle.

Frames: the master in the nHH base frame (origin at the pivot O), the slave in its world frame
(the arm's base); SI units.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..control import NORMAL_STATUSES, SafetySettings
from ..control.passivity import PassivityController
from ..control.safety import Event
from ..errors import InputError, NhhError
from ..hardware import SimulatedIMU
from ..hardware.recording import SessionRecorder
from ..model import Device
from .clutch import ClutchSchedule
from .delay import MAX_DELAY, DelayLine
from .mapping import MAPPINGS, SlaveTarget, TeleopMapping
from .master import HandModel, TeleopFeedback, start_master_loop
from .pink_ik import PinkRcmController
from .rcm_ik import IkStep, RcmIkController, RcmIkSettings
from .scenario import GestureTarget, Scenario
from .servo import FirstOrderServo
from .slave import SlaveRobot
from .tissue import SoftTissue, StiffObstacle, TissueScene

__all__ = ["COLUMNS", "IK_KINDS", "MASTER_STATUSES", "TeleopConfig", "TeleopCycle", "TeleopLog", "TeleopResult",
           "build_tissue", "simulate_teleoperation"]

Vector = NDArray[np.float64]
#: The slave IK formulations: the hand-written QP or pin-pink.
IK_KINDS = ("qp", "pink")
#: The master loop's statuses, in the order of their codes in the log's ``master_status`` column.
MASTER_STATUSES = ("exact", "qp", "fallback", "gravity_clipped", "uncertain", "recovering", "fault", "unhomed",
                   "tracking")
_STATUS_CODE = {s: i for i, s in enumerate(MASTER_STATUSES)}


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of a bilateral run (SI units).

    Parameters
    ----------
    robot : str
        Slave arm (:data:`~nhh_pin.teleop.slave.ARMS`).
    mapping : {"fulcrum", "natural"}
        The master-to-slave mapping.
    scale : float
        Motion scaling k (1:k).
    force_scale : float, optional
        k_f of the force map (default ``scale``: the axial tip force is felt 1:1).
    delay : float
        One-way delay [s] on each channel.
    passivity : bool
        Enable the passivity controller.
    dt : float
        The cycle [s].
    servo_tau : float
        Slave joint servo time constant [s].
    ik : {"qp", "pink"}
        Hand-written QP (:mod:`~nhh_pin.teleop.rcm_ik`) or pin-pink.
    solver : str
        The ``qpsolvers`` backend of the slave QP.
    tissue_stiffness : float
        [N/m] of the soft surface.
    tissue_damping : float
        [N s/m].
    obstacle : bool
        Add a stiff sphere under the tissue.
    insertion : float
        Initial depth [m] of the instrument tip beyond the trocar.
    hand : HandModel
        The surgeon's hand on the master.
    safety : SafetySettings, optional
        The master loop's safety settings.
    imu : bool
        The master carries a simulated IMU on its shaft (:class:`nhh_pin.hardware.SimulatedIMU`:
        1 deg bias, 0.5 deg RMS noise, a unit quaternion (w, x, y, z) as IMUs report it), fed to
        the loop every cycle (the real nHH has one). Without it the loop loses the pose after a
        near-singular stretch.
    imu_seed : int
        Seed of the IMU's noise and bias.

    Raises
    ------
    InputError
        A scale that is not positive, a delay out of ``[0, MAX_DELAY]``, an unknown IK or mapping.
    """

    robot: str = "panda"
    mapping: str = "fulcrum"
    scale: float = 2.0
    force_scale: float | None = None
    delay: float = 0.0
    passivity: bool = False
    dt: float = 1e-3
    servo_tau: float = 0.005
    ik: str = "qp"
    solver: str = "daqp"
    tissue_stiffness: float = 400.0
    tissue_damping: float = 2.0
    obstacle: bool = True
    insertion: float = 0.08
    hand: HandModel = field(default_factory=HandModel)
    safety: SafetySettings | None = None
    imu: bool = True
    imu_seed: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.scale, (int, float)) and math.isfinite(self.scale) and self.scale > 0):
            raise InputError(f"scale: expected a positive motion scaling k (1:k, e.g. 1 to 5), got {self.scale!r}")
        if self.force_scale is not None and not (isinstance(self.force_scale, (int, float))
                                                 and math.isfinite(self.force_scale) and self.force_scale > 0):
            raise InputError(f"force_scale: expected a positive force scaling k_f, got {self.force_scale!r}")
        if not (isinstance(self.delay, (int, float)) and 0.0 <= self.delay <= MAX_DELAY):
            raise InputError(f"delay: expected a one-way delay in [0, {MAX_DELAY}] s, got {self.delay!r}")
        if self.ik not in IK_KINDS:
            raise InputError(f"ik: expected one of {IK_KINDS}, got {self.ik!r}")
        if self.mapping not in MAPPINGS:
            raise InputError(f"mapping: expected one of {MAPPINGS}, got {self.mapping!r}")
        for name in ("dt", "servo_tau"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name}: expected a positive time [s], got {v!r}")

    @property
    def k_f(self) -> float:
        """The force scaling in effect (``force_scale``, default ``scale``)."""
        return self.scale if self.force_scale is None else self.force_scale


@dataclass
class TeleopLog:
    """Per-cycle samples (N rows): see :func:`simulate_teleoperation` for the columns and their units."""

    columns: dict[str, Vector]

    def __getitem__(self, key: str) -> Vector:
        """The column ``key``."""
        return self.columns[key]


@dataclass
class TeleopResult:
    """A bilateral run.

    Attributes
    ----------
    log : TeleopLog
        Per cycle.
    scenario : Scenario
        The timeline.
    config : TeleopConfig
        The settings.
    slave : SlaveRobot
        The slave arm.
    tissue : TissueScene
        The tissue scene.
    limits : numpy.ndarray
        The master's motor limits (4,) [N m].
    events : list of Event
        The master watchdog's events (fault onsets).
    fault_counts : dict
        The master watchdog's count of faulty cycles per kind.
    holds : int
        The slave IK's holds.
    clutch_events : list of (float, str)
        ``(t [s], "press" | "release")``.
    hold_events : list of (float, str)
        ``(t [s], "hold (<master status>)" | "resume")``: the slave held because the master's
        loop was not in normal operation (:data:`nhh_pin.control.NORMAL_STATUSES`).
    """

    log: TeleopLog
    scenario: Scenario
    config: TeleopConfig
    slave: SlaveRobot
    tissue: TissueScene
    limits: Vector
    events: list[Event]
    fault_counts: dict[str, int]
    holds: int
    clutch_events: list[tuple[float, str]]
    hold_events: list[tuple[float, str]]


def _make_ik(slave: SlaveRobot, cfg: TeleopConfig) -> RcmIkController | PinkRcmController:
    settings = RcmIkSettings(solver=cfg.solver)
    if cfg.ik == "pink":
        return PinkRcmController(slave, cfg.dt, settings)
    return RcmIkController(slave, cfg.dt, settings)


def _preview(target: GestureTarget, mapping: TeleopMapping, scenario: Scenario, slave_R0: Vector, depth0: float,
             dt: float = 0.01) -> list[tuple[float, SlaveTarget]]:
    """The slave tip targets ``(t [s], target)`` along the scenario if the master followed the hand's target exactly.

    No push: used to place the tissue below every free-motion tip position.
    """
    clutch = ClutchSchedule(scenario.clutch)
    p, R = target.handle(0.0)
    mapping.engage(R, float(p @ R[:, 2]), slave_R0, depth0)
    last = (R, float(p @ R[:, 2]))
    held: SlaveTarget | None = None
    out = []
    for t in np.arange(0.0, scenario.duration + dt / 2, dt):
        p, R = target.handle(float(t))
        T = float(p @ R[:, 2])
        if clutch.pressed(float(t)):
            if held is None:
                held = mapping.target(*last)
            out.append((float(t), held))
            continue
        if held is not None:
            mapping.engage(R, T, held.rotation, held.depth)
            held = None
        last = (R, T)
        out.append((float(t), mapping.target(R, T)))
    return out


def build_tissue(target: GestureTarget, mapping: TeleopMapping, scenario: Scenario, slave: SlaveRobot,
                 cfg: TeleopConfig, margin: float = 0.004, gap: float = 0.003, radius: float = 0.02) -> TissueScene:
    """The tissue of a scenario (slave world), from the slave targets the gesture would give.

    * a soft patch (horizontal, normal +z, ``radius`` [m]) centred under the tip's position at the
      start of the contact phase, its surface ``gap`` [m] below that tip, and lower if needed so
      that every free-motion tip target over the patch stays ``margin`` [m] above it;
    * a stiff obstacle (sphere of 10 mm) 15 mm under the surface, 30 mm beside the contact point;
    * the hand's push along the shaft (``target.push_depth`` [m]) sized so that the tip aims
      ``scenario.target_penetration`` into the tissue, or less if the master's stroke does not allow
      it (at large motion scalings).

    Without a contact phase: a whole plane ``margin`` below every tip target.

    Raises
    ------
    NhhError
        The instrument is too flat to push into the tissue, or the stroke cannot aim 2 mm deep.
    """
    M0 = slave.tip(slave.q0)
    preview = _preview(target, mapping, scenario, M0.rotation, slave.insertion)
    contact = scenario.contact
    scene = TissueScene()
    if contact is None:
        z_surface = min(tg.position[2] for _, tg in preview) - margin
        scene.contacts.append(SoftTissue(point=np.array([0.0, 0.0, z_surface]), stiffness=cfg.tissue_stiffness,
                                         damping=cfg.tissue_damping))
        return scene
    at = min(preview, key=lambda x: abs(x[0] - contact[0]))[1]
    xy = at.position[:2]
    near = [tg.position[2] for t, tg in preview if not (contact[0] <= t <= contact[1])
            and float(np.sum((tg.position[:2] - xy) ** 2)) < (radius + margin) ** 2]
    z_surface = min([at.position[2] - gap] + [z - margin for z in near])
    dz = -float(at.direction[2])  # depth increase per unit insertion
    if dz < 0.2:
        raise NhhError(f"the instrument is too flat at the contact phase (axis z = {-dz:.2f}) to push into the tissue")
    _, _, _, T_start = target.pose(contact[0])
    lo, _ = target.stroke
    room = (T_start - lo - 0.005) / mapping.scale / dz  # the deepest aim the stroke allows (5 mm spare) [m]
    gap_z = at.position[2] - z_surface
    penetration = min(scenario.target_penetration, room - gap_z)
    if penetration < 0.002:
        raise NhhError(f"the contact push leaves the master's stroke: at 1:{mapping.scale:g} the handle (T = "
                       f"{T_start * 1000:.1f} mm, lower end {lo * 1000:.1f} mm) cannot push the tip "
                       f"{(gap_z + 0.002) * 1000:.1f} mm down to the tissue: use a smaller scale or a larger recentre")
    insert = (gap_z + penetration) / dz
    target.push_depth = insert * mapping.scale
    scene.contacts.append(SoftTissue(point=np.array([xy[0], xy[1], z_surface]), stiffness=cfg.tissue_stiffness,
                                     damping=cfg.tissue_damping, radius=radius))
    if cfg.obstacle:
        r = 0.01
        scene.contacts.append(StiffObstacle(center=np.array([xy[0] + 0.03, xy[1], z_surface - 0.015 - r]), radius=r))
    return scene


#: The log's columns (see :func:`simulate_teleoperation`).
COLUMNS = ("t", "handle", "hand_target", "T", "target", "target_rx", "tip", "tip_error", "rcm_error", "q_slave",
           "q_cmd", "tip_force", "force_received", "requested", "wanted", "rendered", "motor", "clutch", "energy",
           "pc_damping", "ik_ok", "penetration", "cycle_time", "qp_time", "loop_time", "map_time", "slave_time",
           "q_master", "cycle_cpu", "coupled", "master_status", "singularity_index")


class TeleopCycle:
    """One teleoperation cycle, both sides: master loop, mapping and clutch, delayed channels, slave IK, servo, tissue.

    Build once per run, call :meth:`step` every ``cfg.dt`` with the master's readings; it returns
    the master's motor torques [N m] and leaves what the cycle did in its attributes (for logs).
    The master's loop out of normal operation (near a singularity, a fault, no pose) decouples
    like the clutch: the slave holds its last target and the mapping is re-indexed at the current
    poses when the loop is back in normal operation (:data:`nhh_pin.control.NORMAL_STATUSES`).

    Parameters
    ----------
    device : Device
        The master.
    cfg : TeleopConfig
        The settings.
    slave : SlaveRobot
        The slave arm (at its inserted configuration ``q0``).
    tissue : TissueScene
        What the tip touches (slave world).
    clutch : ClutchSchedule
        The clutch presses.
    q0 : array_like
        The master's initial tree configuration (its loop is started there).

    Attributes
    ----------
    loop : HapticLoop
        The master's haptic loop.
    received : SlaveTarget
        The tip target the slave received this cycle (after the delay).
    ik_step : IkStep
        The slave IK's step this cycle.
    q_cmd, q_slave : numpy.ndarray
        The slave's joint command and joints [rad].
    tip, tip_force : numpy.ndarray
        The actual tip (3,) [m] and the tissue's force on it (3,) [N] (slave world).
    pressed, coupled : bool
        Clutch pressed; master and slave coupled.
    loop_time, map_time, slave_time : float
        The cycle's stages [s] (wall clock).
    clutch_events, hold_events : list of (float, str)
        See :class:`TeleopResult`.
    """

    def __init__(self, device: Device, cfg: TeleopConfig, slave: SlaveRobot, tissue: TissueScene,
                 clutch: ClutchSchedule, q0: Vector) -> None:
        self.cfg, self.slave, self.tissue, self.clutch = cfg, slave, tissue, clutch
        dt = self.dt = cfg.dt
        self.ik = _make_ik(slave, cfg)
        self.mapping = TeleopMapping(slave.trocar, kind=cfg.mapping, scale=cfg.scale, force_scale=cfg.k_f)
        pose0 = device.pose(q0)
        M0 = slave.tip(slave.q0)
        self.mapping.engage(pose0.placement.rotation, pose0.T, M0.rotation, slave.insertion)
        self.passivity = PassivityController(dt, enabled=cfg.passivity)
        self.feedback = TeleopFeedback(self.mapping, self.passivity)
        self.loop = start_master_loop(device, self.feedback, q0, cfg.safety)
        first = self.mapping.target(pose0.placement.rotation, pose0.T)
        self.down = DelayLine(cfg.delay, dt, initial=first)
        self.up = DelayLine(cfg.delay, dt, initial=np.zeros(3))
        self.servo = FirstOrderServo(slave.q0, cfg.servo_tau, dt)
        self.q_cmd = slave.q0.copy()
        self.q_slave = slave.q0.copy()
        self.tip = M0.translation.copy()
        self.tip_force = np.zeros(3)
        self.received = first
        self.ik_step = IkStep(np.zeros(slave.model.nv), "ok", 0.0, 0.0, 0.0)
        self.pressed, self.coupled = False, True
        self.loop_time = self.map_time = self.slave_time = 0.0
        self.clutch_events: list[tuple[float, str]] = []
        self.hold_events: list[tuple[float, str]] = []
        self._held: SlaveTarget | None = None
        self._last = first
        self._master_ok = True
        self._twist = np.zeros(6)  # the handle twist of the last cycle with a pose (linear [m/s], angular [rad/s])

    def step(self, encoders: Vector, t: float, imu: object = None) -> Vector:
        """One cycle at time ``t`` [s] with the master's readings ``(theta1, theta2, theta3, T)`` and its IMU.

        Returns the master's motor torques (4,) [N m].
        """
        loop, feedback, mapping = self.loop, self.feedback, self.mapping
        c0 = time.perf_counter()
        feedback.target = None
        tau_m = loop.step(encoders, t, imu=imu)
        c1 = time.perf_counter()
        s = loop.state
        twist = self._twist
        if s is not None:
            twist[:3], twist[3:] = s.linear_velocity, s.angular_velocity
        self.passivity.observe(loop.wanted, twist)
        # mapping and clutch (master side)
        pressed = self.clutch.pressed(t)
        master_ok = s is not None and loop.status in NORMAL_STATUSES
        if pressed != self.pressed:
            self.clutch_events.append((float(t), "press" if pressed else "release"))
            self.pressed = pressed
        if master_ok != self._master_ok:
            self.hold_events.append((float(t), "resume" if master_ok else f"hold ({loop.status})"))
            self._master_ok = master_ok
        decoupled = pressed or not master_ok
        if decoupled or s is None:
            if self._held is None:
                self._held = self._last
            tgt = self._held
        else:
            if self._held is not None:  # re-index at the current poses: the offset is kept
                held = self._held
                mapping.engage(s.rotation, float(s.position @ s.shaft_axis), held.rotation, held.depth)
                self._held = None
                feedback.target = None
            tgt = feedback.target if feedback.target is not None else \
                mapping.target(s.rotation, float(s.position @ s.shaft_axis))
        self._last = tgt
        feedback.active = not decoupled
        self.coupled = not decoupled
        c2 = time.perf_counter()
        # slave side
        rx = self.received = self.down.transmit(tgt)
        step = self.ik_step = self.ik.step(self.q_cmd, rx.position, rx.rotation)
        self.q_cmd += step.v * self.dt
        self.q_slave = self.servo.step(self.q_cmd)
        p_tip = self.slave.tip(self.q_slave).translation.copy()
        v_tip = (p_tip - self.tip) / self.dt
        self.tip = p_tip
        self.tip_force = self.tissue.force(p_tip, v_tip)
        feedback.tip_force = self.up.transmit(self.tip_force)
        c3 = time.perf_counter()
        self.loop_time, self.map_time, self.slave_time = c1 - c0, c2 - c1, c3 - c2
        return tau_m


def simulate_teleoperation(device: Device, cfg: TeleopConfig | None = None, scenario: Scenario | None = None,
                           progress: bool = False, tissue: TissueScene | None = None,
                           record: str | Path | None = None) -> TeleopResult:
    """Run the bilateral chain along ``scenario`` at ``cfg.dt``.

    Parameters
    ----------
    device : Device
        The master (nHH).
    cfg : TeleopConfig, optional
        The settings (default :class:`TeleopConfig`).
    scenario : Scenario, optional
        The timeline (default: the whole gesture with its clutch and contact phases).
    progress : bool
        Show a progress bar.
    tissue : TissueScene, optional
        The tissue (default :func:`build_tissue`).
    record : path, optional
        Record the master's haptic loop to this MCAP file (:class:`~nhh_pin.hardware.recording.SessionRecorder`;
        ``nhh-replay`` plays it back).

    Returns
    -------
    TeleopResult
        The log's columns, per cycle: ``t`` [s]; ``handle`` (3) master handle position [m] (nHH
        base); ``hand_target`` (3) [m]; ``T`` [m]; ``target`` (3) the tip target the slave received
        [m] (slave world) and ``target_rx`` its full rotation (9); ``tip`` (3) the actual tip [m];
        ``tip_error`` [m] |tip - received target|; ``rcm_error`` [m] trocar to shaft line, actual
        joints; ``q_slave``, ``q_cmd`` joints [rad]; ``tip_force`` (3) on the tip [N] (slave world);
        ``force_received`` (3) the tip force as received at the master [N]; ``requested`` (3) the
        scaled, mapped master force before the passivity controller [N]; ``wanted`` (3) the loop's
        request after PC, singularity fade and safety [N]; ``rendered`` (3) the force the motor
        torques apply on the hand [N] (nHH base); ``motor`` (4) [N m]; ``clutch`` (0/1); ``energy``
        the passivity observer [J]; ``pc_damping`` [N s/m]; ``ik_ok`` (0/1); ``penetration`` [m] of
        the tip in the soft tissue; ``cycle_time`` [s] the teleoperation cycle
        (:meth:`TeleopCycle.step`: master loop + mapping + delay + slave IK + servo + tip
        kinematics + tissue; the sensors' simulation excluded), of which ``loop_time`` [s] the
        master's haptic loop, ``map_time`` [s] mapping and clutch, ``slave_time`` [s] the slave
        side, ``qp_time`` [s] the slave QP's own solve; ``cycle_cpu`` [s] the cycle's CPU time
        (this thread only: without the preemption by other processes that the wall-clock
        ``cycle_time`` includes); ``q_master`` the nHH's tree configuration; ``coupled`` (0/1)
        master and slave coupled (not clutched, master loop in normal operation);
        ``master_status`` the loop's status as an index of :data:`MASTER_STATUSES`;
        ``singularity_index`` the master's estimated parallel-singularity index (the loop's, NaN
        without a pose).
    """
    cfg = cfg or TeleopConfig()
    scenario = scenario or Scenario()
    dt = cfg.dt
    slave = SlaveRobot(cfg.robot, insertion=cfg.insertion)
    target = GestureTarget(scenario, device.design.stroke_range)
    if tissue is None:
        tissue = build_tissue(target, TeleopMapping(slave.trocar, kind=cfg.mapping, scale=cfg.scale,
                                                    force_scale=cfg.k_f), scenario, slave, cfg)
    soft = next((c for c in tissue.contacts if isinstance(c, SoftTissue)), None)
    q0 = device.ik(*target.pose(0.0))
    cycle = TeleopCycle(device, cfg, slave, tissue, ClutchSchedule(scenario.clutch), q0)
    loop, feedback, passivity = cycle.loop, cycle.feedback, cycle.passivity
    recorder = None
    if record is not None:
        recorder = SessionRecorder(record)
        recorder.attach(loop)
    imu = SimulatedIMU(output="quaternion", seed=cfg.imu_seed) if cfg.imu else None
    ratios = device.transmission.ratios
    act = device.actuated_idx
    kin = device.kinematics
    n = int(round(scenario.duration / dt)) + 1
    widths = {"handle": 3, "hand_target": 3, "target": 3, "target_rx": 9, "tip": 3, "q_slave": slave.model.nq,
              "q_cmd": slave.model.nq, "tip_force": 3, "force_received": 3, "requested": 3, "wanted": 3,
              "rendered": 3, "motor": 4, "q_master": device.model.nq}
    log = {c: np.zeros((n, widths[c])) if c in widths else np.zeros(n) for c in COLUMNS}
    counter = [0]

    def efforts(t: float, q: Vector, v: Vector) -> Vector:
        k = counter[0]
        # the sensors (simulated hardware, not timed): encoders and the IMU on the shaft
        encoders = q[act]
        shaft = imu.measure(kin.shaft_rotation(q)) if imu is not None else None
        u0 = time.thread_time()
        c0 = time.perf_counter()
        tau_m = cycle.step(encoders, t, shaft)
        c1 = time.perf_counter()
        u1 = time.thread_time()
        # logging (not timed); the hand acts on the true handle pose (the loop's may be stale)
        terms = device.terms(q, check_closure=False, gravity=False)
        P = terms.placement
        pos, R = P.translation, P.rotation
        hp, hR = target.handle(t)
        if k < n:
            L = log
            rx, qs = cycle.received, cycle.q_slave
            L["t"][k] = t
            L["hand_target"][k] = hp
            L["handle"][k] = pos
            L["T"][k] = float(pos @ R[:, 2])
            L["target"][k] = rx.position
            L["target_rx"][k] = rx.rotation.reshape(-1)
            L["tip"][k] = cycle.tip
            L["tip_error"][k] = float(np.linalg.norm(cycle.tip - rx.position))
            L["rcm_error"][k] = float(np.linalg.norm(slave.rcm_error(qs)))
            L["q_slave"][k] = qs
            L["q_master"][k] = q
            L["q_cmd"][k] = cycle.q_cmd
            L["tip_force"][k] = cycle.tip_force
            L["force_received"][k] = feedback.tip_force
            L["requested"][k] = feedback.requested[:3]
            L["wanted"][k] = loop.wanted[:3]
            L["rendered"][k] = loop.applied_force(tau_m) if loop.terms is not None else 0.0
            L["motor"][k] = tau_m
            L["clutch"][k] = float(cycle.pressed)
            L["energy"][k] = passivity.energy
            L["pc_damping"][k] = passivity.damping
            L["ik_ok"][k] = float(cycle.ik_step.status == "ok")
            L["penetration"][k] = soft.penetration(cycle.tip) if soft is not None else 0.0
            L["cycle_time"][k] = c1 - c0
            L["cycle_cpu"][k] = u1 - u0
            L["coupled"][k] = float(cycle.coupled)
            L["qp_time"][k] = cycle.ik_step.solve_time
            L["loop_time"][k] = cycle.loop_time
            L["map_time"][k] = cycle.map_time
            L["slave_time"][k] = cycle.slave_time
            L["master_status"][k] = _STATUS_CODE.get(loop.status, -1)
            L["singularity_index"][k] = loop.terms.singularity_index if loop.terms is not None else math.nan
        counter[0] = k + 1
        # the hand on the handle
        J = terms.J_h
        qa_dot = v[act]
        w_hand = cfg.hand.wrench(t, pos, R, J[:3] @ qa_dot, J[3:] @ qa_dot, hp, hR)
        return np.asarray(tau_m * ratios + J.T @ w_hand)

    try:
        device.simulate(q0, np.zeros(device.model.nv), efforts, dt=dt, duration=scenario.duration, progress=progress)
    finally:
        if recorder is not None:
            recorder.close()
    return TeleopResult(log=TeleopLog(log), scenario=scenario, config=cfg, slave=slave, tissue=tissue,
                        limits=loop.limits.copy(), events=list(loop.events), fault_counts=dict(loop.watchdog.counts),
                        holds=cycle.ik.holds, clutch_events=cycle.clutch_events, hold_events=cycle.hold_events)
