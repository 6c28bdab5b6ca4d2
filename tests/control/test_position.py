"""PositionLoop: the per-cycle contract, the PD law on a cycle, the tracking stop, typed errors for bad input."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import eigh

from nhh_pin.control import (
    POSITION_FAULT_KINDS,
    JointTrajectory,
    PositionLoop,
    PositionSettings,
    SafetySettings,
    joint_move,
)
from nhh_pin.control.position_laws import R_D, R_FF, R_K, R_SIZE
from nhh_pin.errors import InputError, JointLimitError, NhhError, SingularConfigurationError, UnreachablePose
from nhh_pin.hardware import DeployedLoop, SimulatedDevice, TwinErrors

PATHS = [pytest.param(True, id="compiled"), pytest.param(False, id="python")]
DT = 1e-3


def _held(device, compiled, q=None, **settings):
    loop = PositionLoop(device, PositionSettings(**settings), compiled=compiled)
    loop.start(q)
    return loop


def _actuated_inertia(device, q):
    S = device.velocity_map(q)
    return S.T @ device.dynamics.mass_matrix(q) @ S


def _modal_gains(device, q, kp, max_frequency, zeta):
    """K and D by a second formulation: mass-normalised modes of (diag(kp), M) from scipy, frequencies capped."""
    M = _actuated_inertia(device, q)
    w2, modes = eigh(np.diag(kp), M)  # modes.T @ M @ modes = I
    w2c = np.minimum(w2, (2 * math.pi * max_frequency) ** 2)
    K = M @ modes @ np.diag(w2c) @ modes.T @ M
    D = M @ modes @ np.diag(2 * zeta * np.sqrt(w2c)) @ modes.T @ M
    return K, D, w2, M


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0, 0.276), (0.3, 0.15, 0.1, 0.29), (2.0, 0.4, -0.5, 0.23)])
def test_stiffness_and_damping_are_the_capped_modes_of_the_inertia(device, pose):
    q = device.ik(*pose)
    kp = (60.0, 50.0, 70.0, 40000.0)
    loop = PositionLoop(device, PositionSettings(kp=kp, damping_ratio=0.4, max_frequency=35.0))
    row = loop.reference_table(JointTrajectory.from_configurations(device, q[None], DT))[0]
    D, K = row[R_D:R_K].reshape(4, 4), row[R_K:R_SIZE].reshape(4, 4)
    K2, D2, w2, M = _modal_gains(device, q, kp, 35.0, 0.4)
    np.testing.assert_allclose(K, K2, rtol=1e-9, atol=1e-9 * np.abs(K2).max())
    np.testing.assert_allclose(D, D2, rtol=1e-9, atol=1e-9 * np.abs(D2).max())
    assert (w2 > (2 * math.pi * 35.0) ** 2).any()  # a mode was capped (the platform's light torsion) ...
    assert (w2 < (2 * math.pi * 35.0) ** 2).any()  # ... and one kept kp
    # physics: every mode of (K, M) now at most 35 Hz, each damped by zeta (v^T D v = 2 zeta w v^T M v)
    w2k, modes = eigh(K, M)
    assert np.sqrt(w2k).max() <= 2 * math.pi * 35.0 * (1 + 1e-9)
    for k in range(4):
        v = modes[:, k]
        assert v @ D @ v == pytest.approx(2 * 0.4 * math.sqrt(w2k[k]) * (v @ M @ v), rel=1e-9)
    uncapped = PositionLoop(device, PositionSettings(kp=kp, max_frequency=1e3)).reference_table(
        JointTrajectory.from_configurations(device, q[None], DT))[0]
    np.testing.assert_allclose(uncapped[R_K:R_SIZE].reshape(4, 4), np.diag(kp), atol=1e-9 * max(kp))


def test_the_feed_forward_accelerates_the_model_along_the_reference(device):
    loop = PositionLoop(device)

    traj = joint_move(device, device.home(), device.ik(0.4, 0.2, 0.1, 0.3), [1.0] * 3 + [0.1], [10.0] * 3 + [1.0],
                      [200.0] * 3 + [20.0])
    table = loop.reference_table(traj)
    for k in (10, traj.samples // 3, traj.samples // 2):
        q = traj.configurations[k]
        efforts = table[k, 8:12] * device.transmission.ratios
        # the constrained forward dynamics at the reference's rates (gravity, inertia and the velocity terms are
        # all fed forward) gives the reference's acceleration
        v = device.velocity_map(q) @ traj.qd[k]
        a = device.dynamics.forward(q, v, efforts)
        np.testing.assert_allclose(a[device.actuated_idx], traj.qdd[k], rtol=1e-6, atol=1e-6 * np.abs(traj.qdd).max())


@pytest.mark.parametrize("compiled", PATHS)
def test_the_first_command_is_the_pd_plus_gravity_at_the_reference(device, compiled):
    q0 = device.ik(0.3, 0.15, 0.1, 0.29)
    loop = _held(device, compiled, q0)
    s = loop.settings
    qa0 = device.actuated(q0)
    e = np.array([1e-3, -2e-3, 1.5e-3, -2e-5])
    tau = loop.step(qa0 + e, 0.0)
    # independent: the modal stiffness times the error through the transmission, plus the gravity compensation
    K, D, _, _ = _modal_gains(device, q0, s.kp, s.max_frequency, s.damping_ratio)
    expected = -K @ e / device.transmission.ratios + device.gravity_motor_torques(q0)
    assert (np.abs(expected) < s.safety.max_torque_step).all()  # (the slew limit does not bind from zero)
    np.testing.assert_allclose(tau, expected, rtol=1e-9)
    np.testing.assert_allclose(loop.error, -e, rtol=1e-9)  # (round-off of qa0 + e)
    assert loop.status == "holding"
    # the second cycle: the rate estimate is the filtered difference, the damping matrix acts on it
    e2 = e * 0.5
    tau2 = loop.step(qa0 + e2, DT)
    gain = 1 - math.exp(-2 * math.pi * s.velocity_cutoff * DT)
    rate = gain * (e2 - e) / DT
    integral = -np.array(s.ki) * e2 * DT  # (the first cycle has no time step: nothing integrated)
    expected2 = (-K @ e2 - D @ rate + integral) / device.transmission.ratios \
        + device.gravity_motor_torques(q0)
    np.testing.assert_allclose(tau2, np.clip(expected2, tau - 0.08, tau + 0.08), rtol=1e-10)
    np.testing.assert_allclose(loop.qa_dot, rate, rtol=1e-10)


@pytest.mark.parametrize("compiled", PATHS)
def test_the_feedback_effort_is_capped_and_the_output_clipped_and_slewed(device, compiled):
    q0 = device.home()
    loop = _held(device, compiled, q0, max_effort=(0.1, 0.1, 0.1, 1.0), tracking_bound=(1.0, 1.0, 1.0, 0.1))
    qa0 = device.actuated(q0)
    taus = [loop.step(qa0 + np.array([0.5, -0.5, 0.5, -0.05]), k * DT) for k in range(20)]
    g = device.gravity_motor_torques(q0)
    cap = np.array([-0.1, 0.1, -0.1, 1.0]) / device.transmission.ratios + g
    np.testing.assert_allclose(taus[-1], cap, rtol=1e-12)  # kp e is 10 N m: the cap, not the gains
    steps = np.abs(np.diff([np.zeros(4), *taus], axis=0))
    assert steps.max() <= loop.settings.safety.max_torque_step + 1e-15
    loop2 = _held(device, compiled, q0, max_effort=(50.0, 50.0, 50.0, 500.0), tracking_bound=(1.0, 1.0, 1.0, 0.1))
    for k in range(40):
        tau = loop2.step(qa0 + np.array([0.5, -0.5, 0.5, -0.05]), k * DT)
    np.testing.assert_allclose(np.abs(tau), loop2.limits)  # beyond the motors: clipped to their limits


@pytest.mark.parametrize("compiled", PATHS)
def test_the_tracking_stop_latches_and_releases_the_motors_at_the_slew_limit(device, compiled):
    q0 = device.ik(0.3, 0.15, 0.1, 0.29)
    loop = _held(device, compiled, q0)
    qa0 = device.actuated(q0)
    bound = np.array(loop.settings.tracking_bound)
    t = 0.0
    for _ in range(30):  # pushed off by 0.9 of the bound on joint 2: a large command, no stop
        tau = loop.step(qa0 + np.array([0.0, 0.9, 0.0, 0.0]) * bound, t)
        t += DT
    assert loop.stop is None and abs(tau[1]) > 0.03
    before = tau
    tau = loop.step(qa0 + np.array([0.0, 1.01, 0.0, 0.0]) * bound, t)
    step = loop.settings.safety.max_torque_step
    np.testing.assert_allclose(tau, np.sign(before) * np.maximum(np.abs(before) - step, 0.0), atol=1e-15)
    assert np.abs(before).max() > step  # (so the stop cycle itself is a slewed step, not zero at once)
    assert loop.status == "stopped" and loop.stop is not None and loop.stop.kind == "tracking_error"
    assert "theta2" in loop.stop.message and f"{bound[1]:.4g} rad" in loop.stop.message
    assert loop.events[-1] is loop.stop and loop.watchdog.counts["tracking_error"] == 1
    # zero torque through the slew limit: each command moves by the step towards 0 (arithmetic oracle)
    previous = loop.command
    cycles = 1
    while np.any(previous):
        t += DT
        out = loop.step(qa0, t)  # back at the reference: still stopped (latched)
        np.testing.assert_allclose(out, np.sign(previous) * np.maximum(np.abs(previous) - step, 0.0), atol=1e-15)
        previous = out
        cycles += 1
        assert loop.status == "stopped"
    assert cycles <= math.ceil(np.abs(tau).max() / step) + 1
    for _ in range(100):  # at the reference for long (every check passes again): still stopped, the motors off
        t += DT
        np.testing.assert_array_equal(loop.step(qa0, t), np.zeros(4))
        assert loop.status == "stopped" and loop.stop is not None
    stop = loop.stop
    for bad in ([math.nan, 0.0, 0.0, 0.276], qa0 + 5.0):  # a fault after the stop: the motors stay off
        t += DT
        np.testing.assert_array_equal(loop.step(bad, t), np.zeros(4))
        assert loop.stop is stop and loop.status == "stopped"  # a stop, not a passing fault
    for _ in range(20):  # the fault clears: still latched
        t += DT
        np.testing.assert_array_equal(loop.step(qa0, t), np.zeros(4))
    with pytest.raises(NhhError, match="reset"):
        loop.hold()
    loop.step(qa0 + 5.0, t)  # the stop the active fault again (a fault of its own kind) ...
    assert loop.fault is not None and loop.fault.kind == "encoder_out_of_range"
    loop.reset()
    assert loop.stop is None and loop.fault is not None  # ... which reset() does not acknowledge
    for _ in range(loop.settings.safety.recovery_cycles):  # good readings while idle clear it
        t += DT
        loop.step(qa0, t)
    assert loop.fault is None and loop.watchdog.last_fault.kind == "encoder_out_of_range"
    assert stop in loop.events
    np.testing.assert_array_equal(loop.step(qa0, t + DT), np.zeros(4))
    assert loop.status == "idle"
    loop.hold()  # the handle where the reading is
    np.testing.assert_allclose(loop.step(qa0, t + 2 * DT), device.gravity_motor_torques(q0), atol=1e-9)


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("reading, kind", [
    ([math.nan, 0.0, 0.0, 0.276], "non_finite_encoder"),
    ("garbage", "non_finite_encoder"),
    ([0.0, 0.0, 0.0], "non_finite_encoder"),
    ([0.0, 0.0, 0.0, 0.5], "encoder_out_of_range"),
])
def test_bad_readings_are_faults_never_exceptions(device, compiled, reading, kind):
    loop = _held(device, compiled)
    qa0 = device.actuated(device.home())
    loop.step(qa0, 0.0)
    out = loop.step(reading, DT)
    assert loop.status == "fault" and loop.fault is not None and loop.fault.kind == kind
    assert np.isfinite(out).all() and (np.abs(out) <= loop.limits).all()
    np.testing.assert_allclose(out, device.gravity_motor_torques(device.home()), atol=1e-12)  # gravity at the reference
    for k in range(loop.settings.safety.recovery_cycles):
        loop.step(qa0, (2 + k) * DT)
        assert loop.status == ("recovering" if k < loop.settings.safety.recovery_cycles - 1 else "holding")


@pytest.mark.parametrize("compiled", PATHS)
def test_a_bad_clock_is_a_fault(device, compiled):
    loop = _held(device, compiled)
    qa0 = device.actuated(device.home())
    loop.step(qa0, 1.0)
    for t in (1.0, 0.5, 1.2, math.nan, "x"):
        loop.step(qa0, t)
        assert loop.fault is not None and loop.fault.kind in ("clock", "non_finite_encoder")
    assert set(loop.watchdog.counts) == set(POSITION_FAULT_KINDS)


def test_the_compiled_and_python_paths_agree_cycle_by_cycle(device, rng):
    q0 = device.ik(0.3, 0.15, 0.1, 0.29)
    loops = [_held(device, c, q0) for c in (True, False)]
    qa0 = device.actuated(q0)
    outs = [[], []]
    for k in range(300):
        reading = qa0 + rng.normal(scale=1e-4, size=4) * np.array([1, 1, 1, 0.1])
        if k == 100:
            reading = np.full(4, math.nan)
        if k == 250:
            reading = qa0 + np.array([0.0, 0.0, 0.02, 0.0])  # the tracking stop
        for loop, out in zip(loops, outs, strict=True):
            out.append(loop.step(reading.copy(), k * DT))
    np.testing.assert_allclose(outs[0], outs[1], rtol=0, atol=1e-14)
    assert [e.kind for e in loops[0].events] == [e.kind for e in loops[1].events] == ["non_finite_encoder",
                                                                                     "tracking_error"]


@pytest.mark.parametrize("field, value", [
    ("kp", (20.0, -1.0, 20.0, 4000.0)), ("kp", (20.0, 20.0, 20.0)), ("ki", (0.2, math.nan, 0.2, 40.0)),
    ("ki", (0.2, -0.1, 0.2, 40.0)), ("damping_ratio", -0.4), ("damping_ratio", math.inf), ("max_integral", (1, 1, 1, 0)),
    ("inertia_feedforward", 1), ("velocity_feedforward", "yes"), ("max_effort", (0.0, 1.0, 1.0, 1.0)),
    ("tracking_bound", "x"),
    ("max_velocity", (1.0, 1.0, 1.0, math.inf)), ("handle_speed", -0.1), ("velocity_cutoff", True),
    ("coulomb", (0.0, 0.0, -0.01, 0.0)), ("safety", "none"), ("velocity_cutoff", 1e6),
])
def test_bad_settings_are_input_errors_naming_the_field(field, value):
    with pytest.raises(InputError, match=field):
        PositionSettings(**{field: value})


def test_bad_references_are_typed_errors(device):
    loop = PositionLoop(device)
    with pytest.raises(NhhError, match="no reading"):
        loop.hold()
    loop.start()
    with pytest.raises(UnreachablePose, match="tilt"):
        loop.move_to((0.0, math.radians(40), 0.0, 0.3))
    with pytest.raises(UnreachablePose, match="stroke"):
        loop.move_to((0.0, 0.1, 0.0, 0.4))
    with pytest.raises(InputError, match="theta"):
        loop.move_to((0.0, math.nan, 0.0, 0.3))
    with pytest.raises(InputError, match="pose"):
        loop.move_to((0.0, 0.1, 0.3))
    with pytest.raises(InputError, match="space"):
        loop.move_to((0.0, 0.1, 0.0, 0.3), space="cartesian")
    with pytest.raises(InputError, match="move_to"):
        loop.hold((0.5, 0.2, 0.0, 0.3))  # far from the reference
    with pytest.raises(InputError, match="JointTrajectory"):
        loop.follow(np.zeros((10, 4)))
    far = JointTrajectory.from_configurations(device, device.ik(0.5, 0.2, 0.0, 0.3)[None], DT)
    with pytest.raises(InputError, match="starts .* from the reference"):
        loop.follow(far)
    slow = PositionLoop(device, PositionSettings(max_velocity=(0.1, 0.1, 0.1, 0.01)))
    slow.start()
    plan = slow.move_to((0.5, 0.2, 0.0, 0.3))  # along the handle's path: slowed down to the joints' limits
    plan.check((0.1, 0.1, 0.1, 0.01), slow.settings.max_acceleration)
    assert np.abs(plan.qd).max(axis=0)[2] > 0.09  # (theta3 sets the pace)
    with pytest.raises(InputError, match="settings"):
        PositionLoop(device, SafetySettings())
    with pytest.raises(InputError, match="limit"):
        PositionLoop(device, limit="huge")


def test_a_goal_within_the_tracking_bound_of_a_joints_range_is_refused(device):
    """At the stroke's end an overshoot within the tracking bound would read outside the encoders' range: a fault that
    the twin (no end stops) never left, rather than a stop (found by the false-stop census)."""
    lo, hi = device.design.stroke_range
    loop = PositionLoop(device)
    loop.start()
    for T in (lo, lo + 0.0009, hi - 0.0005):
        with pytest.raises(JointLimitError, match=r"T = .* within the tracking bound 0.001 m of its range"):
            loop.move_to((0.0, 0.1, 0.0, T))
    for T in (lo + 0.0011, hi - 0.0011):
        assert loop.move_to((0.0, 0.1, 0.0, T), space="joint").q[-1, 3] == pytest.approx(T, abs=1e-9)


def test_a_joint_move_from_a_moving_reference_starts_from_its_rates(device):
    loop = PositionLoop(device)
    loop.start()
    traj = loop.move_to((0.5, 0.2, 0.0, 0.3))
    qa = device.actuated(device.home())
    for k in range(200):
        loop.step(traj.q[k], k * DT)
    assert loop.status == "moving" and np.abs(loop.rate_reference).max() > 0.1
    with pytest.raises(InputError, match="from rest"):
        loop.move_to((0.0, 0.0, 0.0, 0.28))
    rate = loop.rate_reference
    again = loop.move_to((0.0, 0.0, 0.0, 0.28), space="joint")
    np.testing.assert_allclose(again.qd[0], rate, atol=1e-12)
    np.testing.assert_allclose(again.q[0], loop.reference, atol=1e-12)
    assert qa.shape == (4,)


def test_a_plan_the_motors_cannot_follow_is_refused(device):
    """Near a parallel singularity the feed-forward grows without bound: refused, named, not clipped (review)."""
    goal = (2.618, math.radians(26.0), math.radians(-50.0), 0.331)  # (1 mm inside the stroke: move_to refuses its end)
    loop = PositionLoop(device)
    loop.start()
    with pytest.raises(SingularConfigurationError, match="singularity index of .* below min_singularity_index"):
        loop.move_to(goal)
    assert loop.trajectory is not None and loop.trajectory.samples == 1  # still holding the home
    lax = PositionLoop(device, PositionSettings(min_singularity_index=1e-12))
    lax.start()
    with pytest.raises(UnreachablePose, match="feed-forward of .* N m on motor"):
        lax.move_to(goal)


def test_a_move_to_the_rim_is_refused_or_tracked_without_a_stop_on_the_model(device):
    """Moves to the cone's rim on the exact twin: refused with a typed error before they start, or no stop (review);
    with the floor of 1e-3 (the default's 5e-3 refuses the third too, whose path comes to 1.9e-3)."""
    w = device.design.workspace
    outcomes = []
    with pytest.raises(SingularConfigurationError, match="below min_singularity_index 0.005"):
        _held(device, True).move_to((2.09, 0.9 * w.cone_half_angle, 0.0, 0.30))
    for goal in ((2.09, w.cone_half_angle, 0.0, 0.331), (2.09, w.cone_half_angle, -w.self_rotation_max, 0.30),
                 (2.09, 0.9 * w.cone_half_angle, 0.0, 0.30)):
        loop = PositionLoop(device, PositionSettings(min_singularity_index=1e-3))
        twin = SimulatedDevice(device, device.home())
        deployed = DeployedLoop(loop, twin.encoders, twin.drive)
        loop.start()
        try:
            plan = loop.move_to(goal)
        except (SingularConfigurationError, UnreachablePose):
            outcomes.append("refused")
            continue
        for _ in range(plan.samples + 100):
            deployed.cycle(twin)
        assert loop.stop is None, loop.stop
        outcomes.append("tracked")
    assert outcomes == ["refused", "refused", "tracked"]


def test_a_hand_built_trajectory_is_checked(device):
    loop = PositionLoop(device)
    loop.start()
    good = joint_move(device, device.home(), device.ik(0.3, 0.1, 0.0, 0.28), loop.settings.max_velocity,
                      loop.settings.max_acceleration, loop.settings.max_jerk, DT)
    q = np.array(good.q)
    q[5, 1] = math.nan
    for field, value, match in (("q", q, "JointTrajectory.q"), ("dt", 0.0, "JointTrajectory.dt"),
                                ("dt", math.nan, "JointTrajectory.dt"), ("qd", np.zeros((3, 4)), "JointTrajectory.qd"),
                                ("inertia", np.full_like(good.inertia, math.nan), "JointTrajectory.inertia")):
        with pytest.raises(InputError, match=match):
            dataclasses.replace(good, **{field: value})
    T_out = np.array(good.q)
    T_out[:, 3] = 0.5  # outside the stroke
    with pytest.raises(JointLimitError, match="T = 0.5"):
        loop.follow(dataclasses.replace(good, q=T_out))


@pytest.mark.parametrize("compiled", PATHS)
def test_a_fault_in_mid_move_commands_the_references_gravity_only(device, compiled):
    """Blind encoders in mid-move: the gravity compensation at the reference, not its frozen inertia feed-forward."""
    loop = PositionLoop(device, compiled=compiled)
    loop.start()
    plan = loop.move_to((0.5, 0.2, 0.0, 0.30))
    k_peak = int(np.argmax(np.abs(plan.qdd).max(axis=1)))
    t = 0.0
    for k in range(k_peak + 1):  # perfect tracking up to the peak acceleration
        loop.step(plan.q[k], t)
        t += DT
    inertial = np.abs(loop.feedforward - plan.gravity[k_peak]).max()
    assert inertial > 0.002  # the M qdd part is there at the peak
    for _ in range(30):  # blind: the command slews to the gravity at the reference's sample
        loop.step([math.nan] * 4, t)
        t += DT
    k = min(plan.samples - 1, round((t - DT) / DT))
    np.testing.assert_allclose(loop.command, plan.gravity[k], atol=1e-12)
    assert loop.status == "fault"


def test_hold_in_mid_move_stops_smoothly_and_follow_needs_the_references_rates(device):
    """hold() at the fastest point of a move: a jerk-limited stop, no tracking stop (review: it tripped in 1 cycle)."""
    loop = PositionLoop(device)
    loop.start()
    plan = loop.move_to((0.5, 0.2, 0.0, 0.30))
    k_fast = int(np.argmax(np.abs(plan.qd).max(axis=1)))
    t = 0.0
    for k in range(k_fast + 1):
        loop.step(plan.q[k], t)
        t += DT
    moving = loop.rate_reference
    assert np.abs(moving).max() > 1.0
    with pytest.raises(InputError, match="rate"):  # a trajectory at rest while the reference moves
        loop.follow(JointTrajectory.from_configurations(device, [plan.configurations[k_fast]], DT))
    loop.hold()
    stop = loop.trajectory
    np.testing.assert_allclose(stop.qd[0], moving, atol=1e-9)  # it starts from the reference's rates
    np.testing.assert_allclose(stop.q[-1], plan.q[k_fast], atol=1e-6)  # and comes back where hold() was called
    for i in range(stop.samples + 50):  # the handle follows the new reference from the next cycle on
        loop.step(stop.q[min(i, stop.samples - 1)], t)
        t += DT
    assert loop.stop is None and loop.status == "holding"


def test_hold_in_mid_move_stops_at_the_stop_jerk_sharper_and_shorter_than_a_planned_start(device):
    """hold() mid-move plans with ``stop_jerk`` (600 rad/s^3), not the soft ``max_jerk`` (150) of planned starts: its
    jerk (second difference of the rates) passes max_jerk, stays within stop_jerk, and the joints run less far past
    where hold() was called than with the start's jerk."""
    def stop_after_fastest(settings):
        loop = PositionLoop(device, settings)
        loop.start()
        plan = loop.move_to((0.5, 0.2, 0.0, 0.30), space="joint")
        k_fast = int(np.argmax(np.abs(plan.qd).max(axis=1)))
        for k in range(k_fast + 1):
            loop.step(plan.q[k], k * DT)
        loop.hold()
        return loop.trajectory, plan.q[k_fast]

    s = PositionSettings()
    stop, q_hold = stop_after_fastest(s)
    soft, _ = stop_after_fastest(PositionSettings(stop_jerk=s.max_jerk))
    jerk = np.abs(np.diff(stop.qd, 2, axis=0)).max(axis=0) / DT**2
    assert (jerk <= np.array(s.stop_jerk) * (1 + 1e-6)).all() and (jerk > np.array(s.max_jerk)).any()
    run_past = np.abs(stop.q - q_hold).max(axis=0)
    run_past_soft = np.abs(soft.q - q_hold).max(axis=0)
    j = int(np.argmax(run_past_soft))
    assert run_past[j] < 0.8 * run_past_soft[j] and stop.duration < soft.duration
    with pytest.raises(InputError, match="stop_jerk"):
        PositionSettings(stop_jerk=(600.0, 0.0, 600.0, 60.0))


@pytest.mark.heavy
def test_hold_while_decelerating_to_a_goal_at_the_strokes_end_stops_short_of_it(device):
    """A stop planned from the reference's rates alone started from zero acceleration: called while the reference
    decelerated towards a goal near the stroke's end it re-accelerated, planned past the range and was refused
    (UnreachablePose; review: 18 of 100 instants of this move under the earlier defaults). From the reference's
    acceleration too, every instant's stop stays within the goal."""
    start, goal = (0.0, 0.0, 0.0, 0.225), (0.0, 0.0, 0.0, 0.3305)
    settings = PositionSettings(stop_jerk=(600.0, 600.0, 600.0, 60.0), max_jerk=(600.0, 600.0, 600.0, 60.0))
    plan = None
    for k_hold in range(5, 640, 5):
        loop = PositionLoop(device, settings, compiled=False)
        loop.start(device.ik(*start))
        plan = loop.move_to(goal, space="joint")
        if k_hold >= plan.samples - 1:
            break
        for k in range(k_hold + 1):
            loop.step(plan.q[k], k * DT)
        loop.hold()
        stop = loop.trajectory
        np.testing.assert_allclose(stop.qdd[0], plan.qdd[k_hold], atol=1e-9)  # from the reference's acceleration
        assert stop.q[:, 3].max() <= goal[3] + 1e-9
    assert plan is not None and plan.samples > 300


def test_no_law_compiles_in_a_cycle_after_construction(device):
    """The warm-up compiles every law with the argument types of a cycle: a cold numba cache cost the first two cycles
    153 and 82 ms (position_command_into and rate_check with writable readings; review)."""
    loop = PositionLoop(device)
    laws = {name: getattr(loop.laws, name) for name in dir(loop.laws) if hasattr(getattr(loop.laws, name), "signatures")}
    assert laws, "the compiled law set has numba dispatchers"
    before = {name: len(f.signatures) for name, f in laws.items()}
    loop.start()
    plan = loop.move_to((0.3, 0.15, 0.1, 0.29), space="joint")
    for k in range(min(plan.samples, 60)):
        loop.step(plan.q[k], k * DT)
    assert {name: len(f.signatures) for name, f in laws.items()} == before


def _kicked_hold(device, damping_ratio, cycles):
    """A held pose on a plant that is the model but for two cycles of actuation delay, theta3 kicked at 0.15 rad/s."""
    none = (0.0, 0.0)
    errors = TwinErrors(mass=0, com=0, inertia=0, torque_constant=0, motor_coulomb=none, motor_viscous=none,
                        passive_coulomb=none, passive_viscous=none, slide_coulomb=none, slide_viscous=none,
                        encoder_offset=0, current_noise=0, delay_cycles=2)
    q0 = device.ik(0.3, 0.15, 0.1, 0.28)
    twin = SimulatedDevice(device, q0, errors=errors, seed=0)
    loop = PositionLoop(device, dataclasses.replace(PositionSettings(), damping_ratio=damping_ratio))
    deployed = DeployedLoop(loop, twin.encoders, twin.drive)
    loop.start(q0)
    twin.v = device.velocity_map(twin.q) @ np.array([0.0, 0.0, 0.15, 0.0])
    errors_after = []
    for k in range(cycles):
        deployed.cycle(twin)
        if loop.stop is not None:
            return loop, k, None
        errors_after.append(np.abs(device.actuated(twin.q) - device.actuated(q0))[:3].max())
    return loop, cycles, np.array(errors_after)


def test_the_default_damping_holds_with_two_cycles_of_delay_where_a_lighter_one_does_not(device):
    """The damping ratio alone (0.6, the default) against 0.4, which a drive's second cycle of delay destabilises."""
    loop, _, errors = _kicked_hold(device, PositionSettings().damping_ratio, 1000)
    assert loop.stop is None and errors[500:].max() < 1e-3  # settled to the quantisation's ripple, no stop
    light, k, _ = _kicked_hold(device, 0.4, 1000)
    assert light.stop is not None and k < 500  # the oscillation grows into the rate tracking stop


@pytest.mark.parametrize("pose", [(0.3, 0.15, 0.1, 0.29), (2.0, 0.4, -0.5, 0.23), (-1.0, 0.3, 0.6, 0.3)])
def test_the_velocity_feed_forward_is_lagranges_velocity_terms(device, pose, rng):
    """``C(q, qd) qd`` against a second formulation: Lagrange's equations in the actuated coordinates,
    ``d/dt (M_a u) - 1/2 d(u^T M_a u)/dqa``, with ``M_a = S^T M S`` differentiated by central differences."""
    q = device.ik(*pose)
    qa, u = device.actuated(q), rng.normal(size=4) * [2.0, 2.0, 2.0, 0.2]

    def inertia(x):
        return _actuated_inertia(device, device.fk(x, q_guess=q))

    eps = 1e-6
    M_dot = (inertia(qa + eps * u) - inertia(qa - eps * u)) / (2 * eps)
    grad = np.array([(u @ inertia(qa + eps * e) @ u - u @ inertia(qa - eps * e) @ u) / (2 * eps) for e in np.eye(4)])
    loop = PositionLoop(device)
    traj = JointTrajectory.from_configurations(device, q[None], DT, qd=u[None], qdd=np.zeros((1, 4)))
    h = loop.velocity_efforts(traj)[0]
    np.testing.assert_allclose(h, M_dot @ u - 0.5 * grad, rtol=0, atol=1e-7 * np.abs(h).max())
    assert np.abs(h).max() > 1e-3  # (not a vanishing term)
    row = loop.reference_table(traj)[0]  # in the feed-forward, through the capstans
    ff = device.gravity_motor_torques(q) + h / device.transmission.ratios
    np.testing.assert_allclose(row[R_FF:R_D], ff, rtol=0, atol=1e-12)
    off = PositionLoop(device, PositionSettings(velocity_feedforward=False)).reference_table(traj)[0]
    np.testing.assert_allclose(off[R_FF:R_D], device.gravity_motor_torques(q), rtol=0, atol=1e-12)
