"""The kinematic calibration: exact recovery on synthetic readings, recovery on the realistic twin against its drawn
offsets and IMU errors, the structural non-identifiabilities checked through the kinematics, typed errors."""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import MODULE_SCOPE

import nhh_pin
from nhh_pin.errors import IdentifiabilityError, InputError
from nhh_pin.hardware import SimulatedDevice, TwinErrors
from nhh_pin.identification import (
    CalibrationReadings,
    calibrate,
    collect_readings,
    identifiability,
    pose_plan,
    with_encoder_offsets,
)
from nhh_pin.kinematics.ik import tree_solution
from nhh_pin.model import IdentifiedModel


def _rotvec(rng, angle):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v) * angle


def _synthetic(truth_device, poses, delta, b, a, quantum=None):
    """Exact readings of ``truth_device`` at ``poses``: encoders floored to ``quantum``, IMU ``Exp(b) R Exp(a)``."""
    qs = [truth_device.ik(*p) for p in poses]
    true = np.array([truth_device.actuated(q) for q in qs]) + delta
    quantum = np.zeros(4) if quantum is None else quantum
    enc = true if not np.any(quantum) else np.floor(true / quantum) * quantum
    imu = np.array([pin.exp3(b) @ truth_device.kinematics.shaft_rotation(q) @ pin.exp3(a) for q in qs])
    return CalibrationReadings(enc, imu, quantum)


@pytest.fixture(scope=MODULE_SCOPE)
def plan(device):
    return pose_plan(device, 16)


def test_noiseless_readings_give_back_the_offsets_and_the_imu_rotations(device, plan):
    rng = np.random.default_rng(5)
    delta = np.r_[np.radians([1.2, -0.8, 0.5]), 0.0]
    b, a = _rotvec(rng, math.radians(1.5)), _rotvec(rng, math.radians(2.5))
    res = calibrate(device, _synthetic(device, plan, delta, b, a))
    np.testing.assert_allclose(res.encoder_offset[:3], delta[:3], rtol=0, atol=1e-11)
    np.testing.assert_allclose(res.imu_bias, b, rtol=0, atol=1e-11)
    np.testing.assert_allclose(res.imu_alignment, a, rtol=0, atol=1e-11)
    assert res.sigma < 1e-12 and np.all(res.half_width[res.estimated] < 1e-10)
    assert res.n_poses == 16 and res.dof == 3 * 16 - 9
    np.testing.assert_allclose(res.reading_offset, res.encoder_offset)  # no quantum: the same
    # the corrected IMU reading is the true shaft orientation
    q = device.ik(*plan[3])
    R = device.kinematics.shaft_rotation(q)
    np.testing.assert_allclose(res.correct_imu(pin.exp3(b) @ R @ pin.exp3(a)), R, atol=1e-11)


def test_floored_counts_are_centred_by_half_a_quantum(device):
    """Readings floored to a coarse quantum: the offset before quantisation comes back to a fraction of it.

    Uncentred, the floor would bias every offset by half a quantum (the errors' random part, from where
    each pose falls in its count, is ~0.1 quantum at 40 poses).
    """
    quantum = np.array([2e-4, 2e-4, 2e-4, 1e-5])
    delta = np.r_[np.radians([-0.6, 0.3, 0.9]), 0.0]
    res = calibrate(device, _synthetic(device, pose_plan(device, 40), delta, np.zeros(3), np.zeros(3), quantum))
    err = np.abs(res.encoder_offset[:3] - delta[:3])
    assert err.max() < 0.4 * quantum[0]
    assert np.all(err < 2.0 * res.half_width[:3])
    # what the encoders read minus the truth, on average: the offset less half a count
    np.testing.assert_allclose(res.reading_offset, res.encoder_offset - quantum / 2, atol=1e-15)


def test_the_geometry_is_recovered_up_to_the_common_scale(device, plan):
    """Readings of a device whose 3-RRR differs from the model's, H included: the lengths come back scaled by H."""
    d = device.design
    true_design = dataclasses.replace(
        d, L1=d.L1 + 1.0e-3, L2=d.L2 + 0.6e-3, L3=d.L3 + 0.8e-3, a=d.a + 1.2e-3, H=d.H + 0.5e-3,
        base_angles=(d.base_angles[0], d.base_angles[1] + 0.004, d.base_angles[2] - 0.003),
        platform_angles=(d.platform_angles[0] - 0.005, d.platform_angles[1], d.platform_angles[2] + 0.004))
    truth = nhh_pin.load(true_design)
    rng = np.random.default_rng(8)
    delta = np.r_[np.radians([0.7, -0.4, 0.2]), 0.0]
    b, a = _rotvec(rng, math.radians(1.0)), _rotvec(rng, math.radians(1.0))
    res = calibrate(device, _synthetic(truth, pose_plan(device, 30), delta, b, a), geometry=True)
    scale = d.H / true_design.H  # H is kept nominal: every length comes back in its units
    for name in ("L1", "L2", "L3", "a"):
        assert res.value(name) == pytest.approx(getattr(true_design, name) * scale, abs=1e-9)
    assert res.value("H") == d.H
    for i in (1, 2):
        assert res.value(f"base_angle{i + 1}") == pytest.approx(true_design.base_angles[i], abs=1e-8)
    for i in (0, 1, 2):
        assert res.value(f"platform_angle{i + 1}") == pytest.approx(true_design.platform_angles[i], abs=1e-8)
    np.testing.assert_allclose(res.encoder_offset[:3], delta[:3], atol=1e-8)
    np.testing.assert_allclose(res.imu_alignment, a, atol=1e-8)
    assert res.geometry.L1 == res.value("L1")


def test_the_structural_non_identifiabilities_are_reported_and_true(device):
    kept, dropped = identifiability(device, geometry=True)
    by_name = {x.name: x for x in dropped}
    assert set(by_name) == {"offset_T", "H", "base_angle1"}
    assert "offset_theta1" in kept and "imu_align_z" in kept and "platform_angle1" in kept
    assert by_name["offset_T"].combination == {} and "stroke" in by_name["offset_T"].reason
    assert set(by_name["H"].combination) == {"L1", "L2", "L3", "a"} and "scal" in by_name["H"].reason
    assert {"offset_theta1", "base_angle2", "imu_bias_z"} <= set(by_name["base_angle1"].combination)
    # each claim, through the kinematics rather than the calibration's own model:
    pose = (0.7, math.radians(18), math.radians(20), 0.25)
    q = device.ik(*pose)
    # the stroke does not turn the shaft
    q_other_T = device.ik(*pose[:3], 0.31)
    np.testing.assert_allclose(device.kinematics.shaft_rotation(q_other_T), device.kinematics.shaft_rotation(q),
                               atol=1e-15)
    # every length scaled: the same motor angles for the same shaft orientation (the analytic ik)
    geo = device.design.geometry
    smaller = geo.with_lengths(*(0.95 * geo.design_vector))
    motors = [f"leg{i}_theta" for i in (1, 2, 3)]
    theta = np.array([float(tree_solution(geo, *pose[:3]).joints[m]) for m in motors])
    np.testing.assert_allclose(theta, device.actuated(q)[:3], atol=1e-12)
    np.testing.assert_allclose([float(tree_solution(smaller, *pose[:3]).joints[m]) for m in motors], theta, atol=1e-12)
    # the whole 3-RRR turned about z by g: the shaft turned by g (psi + g, phi + g) needs the motor angles + g
    g = 0.05
    turned = dataclasses.replace(geo, base_angles=tuple(x + g for x in geo.base_angles))
    theta_t = np.array([float(tree_solution(turned, pose[0] + g, pose[1], pose[2] + g).joints[m]) for m in motors])
    np.testing.assert_allclose(np.angle(np.exp(1j * (theta_t - theta - g))), 0.0, atol=1e-12)


def test_on_the_twin_the_offsets_and_imu_errors_come_back(device, plan):
    """Loose, against the twin's drawn values: offsets of 100 counts (2 deg), an IMU mounted 2 deg off, noise."""
    errors = TwinErrors(encoder_offset=100.0, imu_alignment=math.radians(2.0))
    sim = SimulatedDevice(device, device.home(), errors=errors, seed=7, imu=True)
    readings = collect_readings(sim, pose_plan(device, 24), samples=100)
    res = calibrate(device, readings)
    true_offset = sim.twin.encoder_offset * sim.encoders.resolution
    assert np.abs(true_offset[:3]).max() > math.radians(0.5)  # not a trivial zero
    err = np.abs(res.encoder_offset[:3] - true_offset[:3])
    assert err.max() < math.radians(0.1)
    assert np.all(err < 2.0 * res.half_width[:3])  # the intervals are not too narrow
    assert np.all(res.half_width[:3] < math.radians(0.1))
    assert _angle(pin.exp3(res.imu_bias).T @ sim.imu.bias_rotation) < math.radians(0.15)
    assert _angle(pin.exp3(res.imu_alignment).T @ sim.imu.alignment_rotation) < math.radians(0.15)
    assert res.sigma == pytest.approx(math.radians(0.5) / math.sqrt(3 * 100), rel=0.3)  # the averaged noise
    assert [x.name for x in res.not_identifiable] == ["offset_T"] and math.isinf(res.half_width[3])
    # reading - reading_offset is centred on the plant's true joints (its configurations, not the fit's model)
    actual = np.array([device.actuated(q) for q in readings.q_true])
    centred = readings.encoders[:, :3] - res.reading_offset[:3] - actual[:, :3]
    assert np.abs(centred.mean(axis=0)).max() < math.radians(0.05)


@pytest.mark.heavy
def test_on_the_twin_driven_by_the_position_loop(device):
    """The same on a twin homed, driven to each pose and held there by a PositionLoop (a few poses: it is slow)."""
    errors = TwinErrors(encoder_offset=100.0)
    sim = SimulatedDevice(device, device.home(), errors=errors, seed=2, imu=True, held_until=0.2)
    readings = collect_readings(sim, pose_plan(device, 6, tilt_share=0.6), samples=100, mode="position", settle=0.2)
    res = calibrate(device, readings)
    true_offset = sim.twin.encoder_offset * sim.encoders.resolution
    assert np.abs(res.encoder_offset[:3] - true_offset[:3]).max() < math.radians(0.25)
    actual = np.array([device.actuated(q) for q in readings.q_true])
    assert np.abs(actual - device.actuated(device.home())).max() > 0.05  # the loop did move it


def _angle(R):
    return float(np.linalg.norm(pin.log3(R)))


def test_bad_readings_and_pose_sets_are_typed_errors(device, plan):
    good = _synthetic(device, plan, np.zeros(4), np.zeros(3), np.zeros(3))
    enc = good.encoders.copy()
    enc[3, 1] = np.nan
    with pytest.raises(InputError, match=r"encoders: non-finite readings at pose\(s\) \[3\]"):
        CalibrationReadings(enc, good.imu)
    imu = good.imu.copy()
    imu[5, 0, 0] = np.inf
    with pytest.raises(InputError, match=r"imu: non-finite readings at pose\(s\) \[5\]"):
        CalibrationReadings(good.encoders, imu)
    imu = good.imu.copy()
    imu[2] *= 1.1
    with pytest.raises(InputError, match="reading 2 is not a rotation"):
        CalibrationReadings(good.encoders, imu)
    with pytest.raises(InputError, match="shape"):
        CalibrationReadings(good.encoders[:, :3], good.imu)
    with pytest.raises(InputError, match="expected at least 6"):
        calibrate(device, CalibrationReadings(good.encoders[:4], good.imu[:4]))
    with pytest.raises(InputError, match="readings"):
        calibrate(device, {"encoders": good.encoders})
    with pytest.raises(InputError, match="geometry"):
        calibrate(device, good, geometry=("L9",))
    # one pose read eight times: three residuals' worth of information for nine parameters
    same = CalibrationReadings(np.repeat(good.encoders[:1], 8, axis=0), np.repeat(good.imu[:1], 8, axis=0))
    with pytest.raises(IdentifiabilityError, match="do not identify") as info:
        calibrate(device, same)
    assert len(info.value.combinations) >= 6 and info.value.singular_values[-1] < 1e-7 * info.value.singular_values[0]
    # poses on the cone axis only: the shaft is Rz(phi), which commutes with a bias and an alignment about z
    on_axis = [device.ik(0.0, 0.0, phi, 0.27) for phi in np.radians(np.linspace(-40, 40, 8))]
    readings = CalibrationReadings(np.array([device.actuated(q) for q in on_axis]),
                                   np.array([device.kinematics.shaft_rotation(q) for q in on_axis]))
    with pytest.raises(IdentifiabilityError, match="1 combination") as info:
        calibrate(device, readings)
    (null,) = info.value.combinations
    assert abs(null["imu_bias_z"]) == pytest.approx(math.sqrt(0.5), abs=1e-6)
    assert null["imu_align_z"] == pytest.approx(-null["imu_bias_z"], abs=1e-6)


def test_the_offsets_go_into_an_identified_model(device, plan):
    rng = np.random.default_rng(2)
    quantum = np.array([1e-4, 1e-4, 1e-4, 1e-6])
    res = calibrate(device, _synthetic(device, plan, np.r_[np.radians([0.3, 0.2, -0.1]), 0.0], _rotvec(rng, 0.01),
                                       _rotvec(rng, 0.01), quantum))
    base = IdentifiedModel(design_vector=device.design.design_vector, inertial=np.zeros((14, 10)),
                           armature=np.zeros(4), coulomb=np.zeros(14), viscous=np.zeros(14),
                           friction_velocity=np.ones(14), torque_constant_factor=np.ones(4),
                           encoder_offset=np.zeros(4), source="twin seed 3")
    model = with_encoder_offsets(base, res)
    np.testing.assert_array_equal(model.encoder_offset, res.reading_offset)
    np.testing.assert_array_equal(base.encoder_offset, np.zeros(4))  # a copy
    assert model.source.startswith("twin seed 3;") and "16 static poses" in model.source
    back = IdentifiedModel.from_toml(model.to_toml())
    np.testing.assert_array_equal(back.encoder_offset, model.encoder_offset)
    with pytest.raises(InputError, match="result"):
        with_encoder_offsets(base, "offsets")
