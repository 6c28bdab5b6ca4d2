"""The realistic twin: its stated errors, their draw, the plant behind the driver protocol, and what it changes."""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from nhh_pin.analysis.twin_effect import fixture_force, holding_torque_error, released_drift
from nhh_pin.analysis.twin_study import REQUESTS, twin_study
from nhh_pin.control import ConstantWrench
from nhh_pin.errors import InputError
from nhh_pin.hardware import Driver, Hand, SimulatedDevice, SimulatedIMU, TwinErrors
from nhh_pin.hardware.twin_errors import perturbed_inertia, pseudo_inertia

SEEDS = range(40)


@pytest.mark.parametrize("field, value", [
    ("mass", -0.1), ("mass", 1.0), ("mass", math.nan), ("com", math.inf), ("inertia", True), ("torque_constant", "5%"),
    ("motor_coulomb", (0.03, 0.01)), ("motor_viscous", (-1e-4, 1e-4)), ("passive_coulomb", 0.02),
    ("slide_viscous", (0.0, math.nan)), ("stiction_velocity", 0.0), ("stiction_velocity_linear", -1e-5),
    ("encoder_offset", -2), ("current_noise", math.nan), ("dac_resolution", -1.0), ("delay_cycles", 1.5),
    ("delay_cycles", -1), ("imu_bias", math.inf), ("imu_noise", None), ("imu_alignment", -0.01),
])
def test_bad_errors_are_typed_errors_naming_the_field(field, value):
    with pytest.raises(InputError, match=f"TwinErrors.{field}:"):
        TwinErrors(**{field: value})


def test_a_draw_is_its_seed(device):
    a, b, c = (TwinErrors().draw(device, s) for s in (7, 7, 8))
    for name in ("torque_constant_factor", "coulomb", "viscous", "encoder_offset"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))
    for ia, ib in zip(a.inertias, b.inertias, strict=True):
        assert ia.isApprox(ib, 0.0)
    with pytest.raises(InputError, match="seed"):
        TwinErrors().draw(device, 1.5)
    with pytest.raises(InputError, match="device"):
        TwinErrors().draw("nhh", 1)


def _principal(inertia):
    w, V = np.linalg.eigh(np.asarray(inertia.inertia))
    return w, V


def test_every_drawn_link_stays_within_its_bounds_and_physically_consistent(device):
    e = TwinErrors()
    worst = {"mass": 0.0, "com": 0.0, "inertia": 0.0}
    for seed in SEEDS:
        draw = e.draw(device, seed)
        model = draw.plant_model(device)
        for j in range(1, model.njoints):
            cad, plant = device.model.inertias[j], model.inertias[j]
            J = pseudo_inertia(plant)
            np.testing.assert_allclose(J, pin.PseudoInertia.FromInertia(plant).toMatrix(), atol=1e-15)  # second formula
            if cad.mass == 0:
                assert plant.mass == 0
                continue
            assert np.linalg.eigvalsh(J).min() > 0  # positive definite: a real body
            mass_factor = plant.mass / cad.mass
            worst["mass"] = max(worst["mass"], abs(mass_factor - 1))
            worst["com"] = max(worst["com"], float(np.linalg.norm(plant.lever - cad.lever)))
            w, V = _principal(cad)  # along the CAD's principal axes, the mass's change included
            ratio = np.diag(V.T @ np.asarray(plant.inertia) @ V) / w
            worst["inertia"] = max(worst["inertia"], float(np.abs(ratio - 1).max()))
        assert np.all(np.abs(draw.torque_constant_factor - 1) <= e.torque_constant)
        assert np.all(np.abs(draw.encoder_offset) <= e.encoder_offset)
    assert e.mass * 0.9 < worst["mass"] <= e.mass  # the draws span their ranges
    assert e.com * 0.9 < worst["com"] <= e.com + 1e-15
    assert e.inertia * 0.8 < worst["inertia"] <= e.inertia + 1e-12


def test_perturbed_inertia_scales_the_mass_distribution_and_refuses_what_is_not_a_body():
    cad = pin.Inertia(0.3, np.array([0.01, 0.0, 0.02]), np.diag([2e-4, 3e-4, 1.5e-4]))
    same = perturbed_inertia(cad, 1.0, np.zeros(3), np.ones(3))
    assert same.isApprox(cad, 1e-12)
    double = perturbed_inertia(cad, 2.0, np.zeros(3), np.ones(3))  # twice the density: twice the inertia
    np.testing.assert_allclose(double.inertia, 2 * cad.inertia, rtol=1e-12)
    for bad in ((0.0, np.ones(3)), (1.0, np.array([1.0, -1.0, 1.0])), (1.0, np.ones(2))):
        with pytest.raises(InputError, match="positive factors"):
            perturbed_inertia(cad, bad[0], np.zeros(3), bad[1])


def test_the_friction_is_drawn_per_joint_and_reflected_through_the_capstans(device):
    e = TwinErrors()
    draw = e.draw(device, 5)
    act = device.chain.actuated_v
    r = device.transmission.ratios
    motor_c, motor_b = draw.coulomb[act] / r, draw.viscous[act] / r**2
    assert np.all((e.motor_coulomb[0] <= motor_c) & (motor_c <= e.motor_coulomb[1]))
    assert np.all((e.motor_viscous[0] <= motor_b) & (motor_b <= e.motor_viscous[1]))
    passive = np.setdiff1d(np.arange(device.model.nv), act)
    slide = device.model.joints[device.model.getJointId("slide")].idx_v
    for iv in passive:
        lo_c, hi_c = e.slide_coulomb if iv == slide else e.passive_coulomb
        assert lo_c <= draw.coulomb[iv] <= hi_c
        assert draw.stiction_velocity[iv] == (e.stiction_velocity_linear if iv == slide else e.stiction_velocity)
    none = TwinErrors.none().draw(device, 5)
    assert not np.any(none.coulomb) and not np.any(none.viscous)
    assert not np.any(TwinErrors().without_coulomb().draw(device, 5).coulomb)


def test_the_twin_is_a_driver_and_its_plant_is_not_the_model(device):
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    sim = SimulatedDevice(device, q0, errors=TwinErrors(), seed=2)
    assert isinstance(sim, Driver)
    g_cad, g_plant = device.dynamics.gravity(q0), sim.plant.gravity(q0)
    assert np.max(np.abs(g_plant - g_cad) / np.abs(g_cad)) > 0.01  # more than 1 % on some motor
    exact = SimulatedDevice(device, q0)
    assert exact.twin is None and exact.plant is device.dynamics
    none = SimulatedDevice(device, q0, errors=TwinErrors.none(), seed=2)
    np.testing.assert_allclose(none.plant.gravity(q0), g_cad, rtol=1e-12, atol=1e-12)


def test_the_encoders_report_the_drawn_offsets(device):
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    exact = SimulatedDevice(device, q0)
    twin = SimulatedDevice(device, q0, errors=TwinErrors(encoder_offset=50.0), seed=4)
    d = twin.read().counts - exact.read().counts  # the same encoders, calibrated at q0
    assert np.all(np.abs(d - twin.twin.encoder_offset) <= 1.0)
    assert np.abs(twin.twin.encoder_offset).max() > 10


def _quiet(**kw):
    return dataclasses.replace(TwinErrors.none(), **kw)


def test_the_motors_deliver_the_true_torque_constants_one_cycle_late(device):
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    sim = SimulatedDevice(device, q0, errors=_quiet(torque_constant=0.05, delay_cycles=1), seed=6, held_until=1.0)
    cmd = [np.array([1.0, -2.0, 0.5, 3.0]), np.array([-1.0, 0.25, 2.0, -0.5]), np.zeros(4)]
    for c in cmd:
        sim.write(c)
    applied = np.array([tau for _, _, tau in sim.log])
    np.testing.assert_array_equal(applied[0], np.zeros(4))  # the delay: nothing the first cycle
    kt = np.asarray(sim.drive.torque_constant) * sim.twin.torque_constant_factor
    np.testing.assert_allclose(applied[1], kt * cmd[0], rtol=1e-14)
    np.testing.assert_allclose(applied[2], kt * cmd[1], rtol=1e-14)
    assert not np.allclose(kt, sim.drive.torque_constant)


def test_the_dac_quantises_and_the_current_loop_adds_its_noise(device):
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    quantum = 16.0 / 4096
    sim = SimulatedDevice(device, q0, errors=_quiet(dac_resolution=quantum), seed=6, held_until=10.0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        sim.write(rng.uniform(-5, 5, 4))
    i = np.array([tau for _, _, tau in sim.log]) / np.asarray(sim.drive.torque_constant)
    np.testing.assert_allclose(i / quantum, np.round(i / quantum), atol=1e-9)
    commands = np.random.default_rng(0).uniform(-5, 5, (200, 4))
    assert np.abs(i - commands).max() <= quantum / 2 * (1 + 1e-9)  # rounded, not truncated
    noisy = SimulatedDevice(device, q0, errors=_quiet(current_noise=0.01), seed=6, held_until=10.0)
    for _ in range(4000):
        noisy.write(np.full(4, 2.0))
    i = np.array([tau for _, _, tau in noisy.log]) / np.asarray(noisy.drive.torque_constant)
    assert np.abs(i.mean(axis=0) - 2.0).max() < 5 * 0.01 / math.sqrt(4000)
    np.testing.assert_allclose(i.std(axis=0), 0.01, rtol=0.1)


def test_the_twins_imu_carries_the_stated_bias(device):
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    errors = TwinErrors(imu_bias=math.radians(2.0), imu_noise=0.0, imu_alignment=0.0)  # the bias alone
    sim = SimulatedDevice(device, q0, errors=errors, seed=1, imu=True)
    R_true = device.kinematics.shaft_rotation(q0)
    angle = np.linalg.norm(pin.log3(sim.read().imu @ R_true.T))
    assert angle == pytest.approx(math.radians(2.0), rel=1e-9)
    assert SimulatedDevice(device, q0, imu=False).read().imu is None
    assert isinstance(SimulatedDevice(device, q0, imu=True).imu, SimulatedIMU)
    with pytest.raises(InputError, match="imu"):
        SimulatedDevice(device, q0, imu="yes")
    with pytest.raises(InputError, match="errors"):
        SimulatedDevice(device, q0, errors={"mass": 0.1})
    with pytest.raises(InputError, match="dt"):
        SimulatedDevice(device, q0, dt=math.nan)


def test_the_imu_has_its_own_stream(device):
    """imu=True does not change the current loop's noise of the same seed."""
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    runs = []
    for imu in (False, True):
        sim = SimulatedDevice(device, q0, errors=_quiet(current_noise=0.01), seed=5, imu=imu, held_until=1.0)
        for _ in range(20):
            sim.write(np.ones(4))
        runs.append(np.array([tau for _, _, tau in sim.log]))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("kwargs, match", [
    ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"), ({"seed": "a"}, "seed"), ({"substeps": 0}, "substeps"),
    ({"held_until": math.nan}, "held_until"), ({"hand": "hand"}, "hand"),
])
def test_bad_arguments_of_the_simulated_device_are_typed_errors(device, kwargs, match):
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    with pytest.raises(InputError, match=match):
        SimulatedDevice(device, q0, errors=TwinErrors(), **kwargs)
    with pytest.raises(InputError, match=match):
        SimulatedDevice(device, q0, **kwargs)


def test_bad_hands_and_joint_lists_are_typed_errors(device):
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    for kwargs, match in (({"target_rotation": 2 * np.eye(3)}, "target_rotation"),
                          ({"target_rotation": np.diag([1.0, 1.0, -1.0])}, "target_rotation"),
                          ({"stiffness": -1.0}, "stiffness"), ({"rotational_damping": math.inf}, "rotational_damping"),
                          ({"release_time": math.nan}, "release_time"), ({"target": (0, 0, 0)}, "target"),
                          ({"target_rotation": lambda t: 2 * np.eye(3)}, "target_rotation"),
                          ({"target_rotation": lambda t: "east"}, "target_rotation")):
        with pytest.raises(InputError, match=f"Hand.{match}"):
            Hand(**{"target": lambda t: np.zeros(3), **kwargs})
    late = Hand(lambda t: np.zeros(3), target_rotation=lambda t: np.eye(3) if t < 1.0 else np.full((3, 3), np.nan))
    assert np.array_equal(late.rotation_at(0.5), np.eye(3))
    with pytest.raises(InputError, match="Hand.target_rotation"):
        late.rotation_at(2.0)
    sim = SimulatedDevice(device, q0)
    for joints in ((1.0,), 1, (), (0, 4), (True,)):
        with pytest.raises(InputError, match="joints"):
            sim.jam(0.0, joints)
        with pytest.raises(InputError, match="joints"):
            sim.freeze_encoders(0.0, joints)
    assert TwinErrors(mass=np.float32(0.1)).mass == pytest.approx(0.1)


@pytest.mark.parametrize("errors", [None, TwinErrors()], ids=["exact", "twin"])
def test_a_jammed_joint_stays_while_the_others_move(device, errors):
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    sim = SimulatedDevice(device, q0, errors=errors, seed=3)
    sim.jam(at=0.01, joints=(1,))
    with pytest.raises(InputError, match="joints"):
        sim.jam(at=0.0, joints=(4,))
    with pytest.raises(InputError, match="at"):
        sim.jam(at=math.nan, joints=(0,))
    push = np.array([0.3, 0.3, 0.3, 1.0])  # currents [A]: everything would move
    for _ in range(10):
        sim.write(push)
    jammed_at = device.actuated(sim.q)[1]
    for _ in range(40):
        sim.write(push)
    qa = device.actuated(sim.q)
    assert abs(qa[1] - jammed_at) < 1e-12
    assert np.abs(qa - device.actuated(q0))[[0, 2, 3]].max() > 1e-3


def test_the_exact_twin_holds_still_under_its_own_compensation_and_the_twin_drifts(device):
    """The control experiment: on the exact twin the CAD compensation is right; on the twin it is not."""
    q0 = device.ik(0.5, 0.3, -0.2, 0.24)
    exact = released_drift(device, q0, None, duration=0.3)
    twin = released_drift(device, q0, TwinErrors().without_coulomb(), seed=1, duration=0.3)
    assert np.linalg.norm(exact, axis=1).max() < 5e-5
    assert np.linalg.norm(twin[-1]) > 1e-3


def test_the_true_holding_torque_holds_the_twin_still(device):
    """holding_torque_error against the plant: fed (CAD command - error) the twin's motors hold it at rest."""
    q0 = device.ik(0.5, 0.3, -0.2, 0.24)
    errors = _quiet(mass=0.15, com=0.005, inertia=0.2, torque_constant=0.05)
    sim = SimulatedDevice(device, q0, errors=errors, seed=9)
    err = holding_torque_error(device, sim)
    assert np.abs(err).max() > 1e-4  # the CAD's compensation is off
    hold = (sim.drive.currents(device.gravity_motor_torques(q0))  # what holds the plant, as a current command
            - err / np.asarray(sim.plant_drive.torque_constant))
    p0 = sim.handle_position()
    for _ in range(200):
        sim.write(hold)
    assert np.linalg.norm(sim.handle_position() - p0) < 2e-6
    exact = SimulatedDevice(device, q0)
    assert np.abs(holding_torque_error(device, exact)).max() < 0.02 * np.abs(device.gravity_motor_torques(q0)).max()


def test_the_fixture_reads_the_request_on_the_exact_twin(device):
    """Statics: on a plant that is the model, the fixture holding the four DOF reads the request, and no torque.

    A second integrator: the exact twin (one RK4 step per cycle, the fixture held over it) and the twin
    with no error (sub-steps, the fixture re-evaluated at each) read the same.
    """
    q0 = device.ik(0.5, 0.3, -0.2, 0.24)
    res = fixture_force(device, q0, [0.0, 2.0, 0.0], None)
    np.testing.assert_allclose(res.read, [0.0, 2.0, 0.0], atol=0.01)
    assert res.error < 0.01 and np.linalg.norm(res.torque_read) < 1e-3
    none = fixture_force(device, q0, [0.0, 2.0, 0.0], TwinErrors.none(), seed=1)
    np.testing.assert_allclose(none.read, res.read, atol=1e-6)
    twin = fixture_force(device, q0, [0.0, 2.0, 0.0], TwinErrors().without_coulomb(), seed=1)
    assert twin.error > 10 * res.error  # the twin's errors show
    with pytest.raises(InputError, match="force"):
        fixture_force(device, q0, [0.0, math.nan, 0.0], None)
    with pytest.raises(InputError, match="window"):
        fixture_force(device, q0, [0.0, 2.0, 0.0], None, settle=0.1, window=0.2)


def test_a_constant_wrench_is_validated_and_copied():
    w = ConstantWrench([1.0, 2.0, 3.0, 0.0, 0.0, 0.1])
    out = w.wrench(None)
    out[0] = 99.0
    assert w.wrench(None)[0] == 1.0
    for bad in ([1.0, 2.0], [math.nan] * 6, "force"):
        with pytest.raises(InputError, match="ConstantWrench"):
            ConstantWrench(bad)


class _CountingHand(Hand):
    def __post_init__(self):
        super().__post_init__()
        self.times = []

    def force(self, t, position, velocity):
        self.times.append(t)
        return super().force(t, position, velocity)


@pytest.mark.parametrize("errors, substeps", [(None, 1), (TwinErrors(), 4), (TwinErrors(), 3)])
def test_the_hand_is_asked_at_every_substep_at_its_time(device, errors, substeps):
    q0 = device.ik(0.5, 0.3, -0.2, 0.24)
    p = device.pose(q0).placement.translation.copy()
    hand = _CountingHand(lambda t: p, tremor=0.0)
    sim = SimulatedDevice(device, q0, errors=errors, seed=1, hand=hand, substeps=substeps)
    for _ in range(5):
        sim.write(np.zeros(4))
    expected = np.arange(5 * substeps) * (1e-3 / substeps)  # the exact twin: once per cycle, at its start
    np.testing.assert_allclose(hand.times, expected, atol=1e-15)


def test_a_stiff_fixture_is_stable_on_the_twin(device):
    """A stiff fixture (2e4 N/m) is stable on the twin's sub-steps and pulls the handle back to its point."""
    q0 = device.ik(0.5, 0.3, -0.2, 0.24)
    p = device.pose(q0).placement.translation.copy()
    sim = SimulatedDevice(device, q0, errors=TwinErrors(), seed=2,
                          hand=Hand(lambda t: p + np.array([0.002, 0.0, 0.0]), stiffness=2e4, damping=100.0, tremor=0.0))
    for _ in range(300):
        sim.write(np.zeros(4))
    assert np.linalg.norm(sim.handle_position() - p - np.array([0.002, 0.0, 0.0])) < 1e-3
    assert np.all(np.isfinite(sim.hand_force))


def test_the_twin_study_summarises_its_arrays(device):
    """The README's figures: the summary recomputed by numpy from the study's arrays; the control near zero."""
    st = twin_study(device.design, "paper", seeds=[0], n_poses=2, n_fixture=1, duration=0.05)
    s = st.summary()
    assert st.drift.shape == (1, 2) and st.holding_error.shape == (1, 2, 4) and st.fixture_viscous.shape == (1, 1, 3, 3)
    assert not st.failures and s["failures"] == 0
    assert s["drift_mm_max"] == pytest.approx(1e3 * st.drift.max()) and s["drift_exact_mm_max"] < 1e-6
    np.testing.assert_allclose(s["holding_error_rms_mNm"], 1e3 * np.sqrt((st.holding_error[0] ** 2).mean(axis=0)))
    np.testing.assert_allclose(st.holding_torque, [device.gravity_motor_torques(device.ik(*p)) for p in st.poses])
    assert s["fixture_exact_error_N_max"] < 0.01  # the exact twin reads the 2 N requests
    along = np.array([st.fixture_friction[0, 0, r] @ REQUESTS[r] / 2.0 for r in range(3)])
    assert s["fixture_friction_along_N_mean"] == pytest.approx(along.mean())


@pytest.mark.parametrize("errors", [None, TwinErrors().without_coulomb()], ids=["exact", "twin"])
def test_a_falling_handle_stops_on_the_strokes_end_and_loses_energy_there(device, errors):
    """The translation's end stop: inelastic (the mechanical energy does not grow through the impact), exactly on
    the stroke's end afterwards; without end stops the handle leaves the stroke."""
    q0 = device.ik(0.3, 0.2, 0.0, 0.225)  # shaft tilted, the handle low: it falls along the shaft onto T = 0.22 m
    lo = device.lower[device.actuated_idx[3]]
    sim = SimulatedDevice(device, q0, errors=errors, seed=2)
    plant = sim.plant
    energy = [plant.kinetic_energy(sim.q, sim.v) + plant.potential_energy(sim.q)]
    T = []
    for _ in range(300):  # (the twin's viscous friction slows the fall: 5-26 N s/m along the shaft)
        sim.write(np.zeros(4))
        energy.append(plant.kinetic_energy(sim.q, sim.v) + plant.potential_energy(sim.q))
        T.append(device.actuated(sim.q)[3])
    T = np.array(T)
    k = int(np.argmax(T == lo))
    assert T[k] == lo and (T[k:] == lo).all() and (T >= lo).all()  # on the stop from its arrival on
    assert np.diff(energy).max() < 1e-6 * abs(energy[0])  # never gains energy, at the impact included
    assert energy[k] - energy[k + 1] > 0 or energy[k - 1] - energy[k] > 0  # (the impact dissipates)
    free = SimulatedDevice(device, q0, errors=errors, seed=2, end_stops=False)
    for _ in range(k + 20):
        free.write(np.zeros(4))
    assert device.actuated(free.q)[3] < lo - 1e-3
    with pytest.raises(InputError, match="end_stops"):
        SimulatedDevice(device, q0, end_stops=1)


def test_a_handle_on_its_stop_leaves_it_when_the_motor_pulls_it_in(device):
    q0 = device.ik(0.3, 0.2, 0.0, 0.221)
    sim = SimulatedDevice(device, q0)
    for _ in range(60):
        sim.write(np.zeros(4))
    lo = device.lower[device.actuated_idx[3]]
    assert device.actuated(sim.q)[3] == lo
    push = sim.drive.currents(np.r_[device.gravity_motor_torques(sim.q)[:3], 0.0] + [0, 0, 0, 0.3])
    for _ in range(30):  # the translation motor drives the handle up the shaft: off the stop
        sim.write(push)
    assert device.actuated(sim.q)[3] > lo + 1e-3


@pytest.mark.parametrize("errors, tol", [(None, 1e-4), (TwinErrors.none(), 1e-2)], ids=["exact", "sub-stepped"])
@pytest.mark.parametrize("turning", [False, True], ids=["position", "position and self-rotation"])
def test_the_hands_work_is_the_energy_the_device_gained(device, turning, errors, tol):
    """A twin without friction, its motors off: the hand's work (SimulatedDevice.hand_work) equals the kinetic plus
    gravity potential energy it gave the device, over a second of a motion that turns back, the hand's
    self-rotation turning too. The exact twin (RK4 per cycle) to 1e-4 of the work; the twin's integrator (four
    semi-implicit sub-steps per cycle, the hand's efforts re-evaluated at each) to 1 %: its own energy error."""
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    pose = device.pose(q0).placement
    p0, R0, s0 = pose.translation.copy(), pose.rotation.copy(), pose.rotation[:, 2].copy()
    rotation = (lambda t: pin.exp3(s0 * 0.3 * math.sin(5.0 * t)) @ R0) if turning else None
    hand = Hand(lambda t: p0 + np.array([0.02, -0.01, 0.015]) * math.sin(4.0 * t), stiffness=800.0, damping=5.0,
                tremor=0.0, target_rotation=rotation, rotational_stiffness=0.5 if turning else 0.0)
    sim = SimulatedDevice(device, q0, hand=hand, errors=errors, seed=0)

    def energy():
        return 0.5 * sim.v @ sim.plant.mass_matrix(sim.q) @ sim.v + sim.plant.potential_energy(sim.q)

    e0, works = energy(), []
    for _ in range(1000):
        sim.write(np.zeros(4))
        works.append(sim.hand_work)
    assert max(abs(w) for w in works) > 0.01   # the hand did work, both ways
    assert min(np.diff(works)) < 0 < max(np.diff(works))
    assert sim.hand_work == pytest.approx(energy() - e0, abs=tol * max(abs(w) for w in works))


def test_a_hand_taken_away_does_no_more_work(device):
    """The exact twin, motors off: the hand's work follows the energy through a stretch without a hand and a new one."""
    q0 = device.ik(0.3, 0.2, 0.1, 0.26)
    p0 = device.pose(q0).placement.translation.copy()
    sim = SimulatedDevice(device, q0, hand=Hand(lambda t: p0 + [0.02 * math.sin(4.0 * t), 0.0, 0.01], stiffness=800.0,
                                                damping=5.0, tremor=0.0))

    def energy():
        return 0.5 * sim.v @ sim.plant.mass_matrix(sim.q) @ sim.v + sim.plant.potential_energy(sim.q)

    e0 = energy()
    for _ in range(200):
        sim.write(np.zeros(4))
    with_hand = sim.hand_work
    assert abs(with_hand) > 1e-3 and with_hand == pytest.approx(energy() - e0, rel=1e-4)
    sim.hand = None
    qa = device.actuated(sim.q)
    for _ in range(200):   # the device moves on by itself (falls, swings): no work crosses the port
        sim.write(np.zeros(4))
    assert np.abs(device.actuated(sim.q) - qa).max() > 1e-3 and sim.hand_work == pytest.approx(with_hand, abs=1e-12)
    e2 = energy()
    sim.hand = Hand(lambda t: p0, stiffness=800.0, damping=5.0, tremor=0.0)
    for _ in range(200):
        sim.write(np.zeros(4))
    assert sim.hand_work - with_hand == pytest.approx(energy() - e2, rel=1e-4, abs=1e-7)
