"""Assembly modes: fk never picks one silently; the IMU singles one out; warm steps refuse a mode change."""

import math
import re

import numpy as np
import pinocchio as pin
import pytest

import nhh_pin
from nhh_pin.analysis.pose_sensing import mode_census, sample_poses
from nhh_pin.hardware import SimulatedIMU


def _gap(device, a, b, axis_only=False):
    Ra, Rb = device.kinematics.shaft_rotation(a), device.kinematics.shaft_rotation(b)
    if axis_only:
        return math.acos(min(1.0, float(Ra[:, 2] @ Rb[:, 2])))
    return float(np.linalg.norm(pin.log3(Ra.T @ Rb)))


def _multi_mode_pose(device, rng, axis_only=False):
    """A random task pose whose actuated values allow two or more assembly modes, with its q."""
    while True:
        pose = device.random_pose(rng)
        q = device.ik(*pose)
        modes = device.assembly_modes(device.actuated(q))
        if len(modes) >= 2:
            angles = [_gap(device, q, m, axis_only) for m in modes if np.abs(m - q).max() > 1e-6]
            if min(angles) > math.radians(10):  # modes the IMU can tell apart
                return pose, q, modes


def test_fk_without_sensing_refuses_several_modes_with_every_candidate(device, rng):
    pose, q, modes = _multi_mode_pose(device, rng)
    qa = device.actuated(q)
    with pytest.raises(nhh_pin.AmbiguousAssembly) as info:
        device.fk(qa)
    cands = info.value.candidates
    assert len(cands) == len(modes) >= 2
    assert any(np.abs(c - q).max() < 1e-9 for c in cands)  # the true one is among them
    for c in cands:  # each a genuine assembly: loops closed, same actuated values, distinct handle poses
        assert device.closure_residual(c) < 1e-10
        np.testing.assert_allclose(device.actuated(c), qa, atol=1e-12)
    p = [device.pose(c).placement.translation for c in cands]
    assert min(np.linalg.norm(a - b) for i, a in enumerate(p) for b in p[i + 1:]) > 1e-3
    assert isinstance(info.value, nhh_pin.AssemblyError) and isinstance(info.value, nhh_pin.NhhError)


@pytest.mark.parametrize("output", ["rotation", "quaternion", "axis"])
def test_fk_with_the_shaft_orientation_picks_the_true_mode(device, rng, output):
    imu = SimulatedIMU(output=output, seed=4)
    for _ in range(3):
        _, q, _ = _multi_mode_pose(device, rng, axis_only=output == "axis")
        got = device.fk(device.actuated(q), shaft_orientation=imu.measure(device.kinematics.shaft_rotation(q)))
        np.testing.assert_allclose(got, q, atol=1e-9)


def test_an_orientation_that_fits_no_mode_is_an_assembly_error(device, rng):
    _, q, modes = _multi_mode_pose(device, rng)
    R = device.kinematics.shaft_rotation(q)
    far = pin.exp3(np.array([0.0, 0.0, 1.0]) * 0.0) @ pin.exp3(np.array([1.0, 0.0, 0.0]) * math.radians(40)) @ R
    if all(np.linalg.norm(pin.log3(far.T @ device.kinematics.shaft_rotation(m))) > math.radians(3) for m in modes):
        with pytest.raises(nhh_pin.AssemblyError, match="deg"):
            device.fk(device.actuated(q), shaft_orientation=far)
    with pytest.raises(nhh_pin.InputError):
        device.fk(device.actuated(q), shaft_orientation=[0.0, 0.0, 2.0])  # not a unit axis


def test_fk_with_a_unique_mode_needs_no_sensing(device):
    q = device.home()
    assert len(device.assembly_modes(device.actuated(q))) == 1
    np.testing.assert_allclose(device.fk(device.actuated(q)), q, atol=1e-9)


def test_a_warm_step_never_crosses_to_the_other_side_of_a_mode_boundary(device, rng):
    """The documented rule: the kernel determinant keeps its sign across an accepted warm step."""
    kin = device.kinematics
    both_reached = 0
    for _ in range(4):
        _, q, modes = _multi_mode_pose(device, rng)
        qa = device.actuated(q)
        for other in (m for m in modes if np.abs(m - q).max() > 1e-6):
            reached = set()
            b0, p0 = kin.reduced(q)
            b1, p1 = kin.reduced(other)
            for s_ in np.linspace(0.05, 0.95, 19):  # guesses between the two modes
                guess = kin.tree(qa, b0 + s_ * (b1 - b0), p0 + s_ * (p1 - p0))
                res = kin.warm_checked(qa, guess, max_step=10.0)
                fast = kin.warm_fast(qa, guess, max_step=10.0)  # the compiled step fk takes: the same verdict
                assert fast.status == res.status
                if res.q is None:
                    continue
                np.testing.assert_allclose(fast.q, res.q, rtol=0, atol=1e-12)
                assert np.sign(res.determinant) == np.sign(kin.determinant(guess))
                hit = [k for k, m in enumerate(modes) if np.abs(res.q - m).max() < 1e-9]
                assert hit  # lands on a genuine mode
                reached.add(hit[0])
            both_reached += len(reached) >= 2
        np.testing.assert_allclose(kin.warm(qa, q), q, atol=1e-12)  # and from the mode itself, stays there
    assert both_reached > 0  # guesses on either side reach their own mode: the rule is not vacuous


def test_mode_census_imu_never_picks_a_wrong_mode(device):
    """The README's 10,000-pose census, in small: every pick of the IMU-based fk is right."""
    rng = np.random.default_rng(2024)
    census = mode_census(device, sample_poses(device, 150, rng), SimulatedIMU(seed=9))
    assert census.poses == 150 and census.missed == 0
    assert census.imu_wrong == 0 and census.imu_inconsistent == 0
    assert census.unique_right + census.refused == 150  # without the IMU: right or refused, never wrong
    assert census.refused > 30  # several modes are common: the refusal is exercised
    assert census.imu_right > census.unique_right  # the IMU resolves most of them
    assert census.imu_right + census.imu_ambiguous == 150
    assert len(census.multi_mode) == census.refused and len(census.ambiguous) == census.imu_ambiguous


#: Poses of the 10,000-pose census (seed 0) whose true mode the enumeration once missed: near a fold,
#: its twin lies 5e-4 to 9e-2 rad away, one of the two a near-double root with no sign change.
NEAR_FOLD = [(2.062330853421334, 0.4259245128630719, -0.8364863950782152, 0.30013157894193443),
             (-2.1629273606605497, 0.4487081783461596, 0.18452295739171765, 0.27484917722805924),
             (2.0147855780864576, 0.4390544275374095, -0.8294011421231156, 0.31790896913154315),
             (-0.14923672225212758, 0.4338183377809757, 0.15038702653402447, 0.2278612102444917),
             (1.2566331690604144, 0.38314154064992034, -0.4937959388948217, 0.24766879083931215),
             (1.251173038719008, 0.23646745234902136, -0.5409292996100756, 0.28169935012876157),
             (2.8833346236121997, 0.3300702701538401, -0.5610165347337767, 0.2850998006982034)]


@pytest.mark.parametrize("pose", NEAR_FOLD)
def test_the_enumeration_finds_both_modes_of_a_near_fold_pair(device, pose):
    q = device.ik(*pose)
    modes = device.assembly_modes(device.actuated(q))
    assert any(np.abs(m - q).max() < 1e-9 for m in modes)
    assert len(modes) >= 2  # and its twin: with an IMU this pose is refused as ambiguous, never picked wrong
    with pytest.raises(nhh_pin.AmbiguousAssembly):
        device.fk(device.actuated(q), shaft_orientation=device.kinematics.shaft_rotation(q))


@pytest.mark.slow
@pytest.mark.heavy
def test_imu_based_fk_over_10000_poses_never_picks_a_wrong_mode(device):
    """The issue's sweep: 10,000 random task poses (whole cone, full stroke, |phi| <= 50 deg, a quarter at the rim)."""
    rng = np.random.default_rng(0)
    imu = SimulatedIMU(seed=1)
    right = ambiguous = 0
    for pose in sample_poses(device, 10_000, rng):
        q = device.ik(*pose)
        try:
            got = device.fk(device.actuated(q), shaft_orientation=imu.measure(device.kinematics.shaft_rotation(q)))
        except nhh_pin.AmbiguousAssembly as exc:
            ambiguous += 1
            assert any(np.abs(c - q).max() < 1e-7 for c in exc.candidates)  # refused, the true mode among them
            continue
        assert np.abs(got - q).max() < 1e-7, pose  # never a wrong mode
        right += 1
    assert right + ambiguous == 10_000 and ambiguous < 1500


def test_the_warm_step_never_accepts_a_solution_across_the_singular_surface(device):
    """Near a fold, Newton from a guess can converge to the other assembly mode: refused as "mode_change".

    Guesses around a near-fold pose (the reduced coordinates perturbed by up to 0.3 rad): every
    accepted result has the sign of the kernel determinant at its guess; some guesses do land across
    (so the refusal is exercised, not vacuous).
    """
    kin = device.kinematics
    q = device.ik(*NEAR_FOLD[1])
    qa = device.actuated(q)
    beta1, phi = kin.reduced(q)
    rng = np.random.default_rng(0)
    statuses = []
    for _ in range(400):
        db, dp = rng.uniform(-0.3, 0.3, 2) * rng.choice([1.0, 0.1, 0.01])
        guess = kin.tree(qa, beta1 + db, phi + dp)
        res = kin.warm_checked(qa, guess)
        statuses.append(res.status)
        if res.status == "ok":
            assert res.q is not None
            assert kin.determinant(res.q) * kin.determinant(guess) > 0.0
    assert statuses.count("mode_change") >= 5 and statuses.count("ok") >= 100, {s: statuses.count(s) for s in set(statuses)}


def test_a_refused_warm_step_falls_back_to_the_mode_nearest_the_guess_only_when_clear(device):
    """``solve(qa, guess)`` after a refused warm step: the mode nearest the guess in the passive joints if the
    next one is at least twice as far, else AmbiguousAssembly naming the modes (the docstring's rule)."""
    kin = device.kinematics
    q = device.ik(*NEAR_FOLD[1])
    qa = device.actuated(q)
    beta1, phi = kin.reduced(q)
    modes = kin.assembly_modes(qa)
    assert len(modes) >= 2
    pas = device.chain.passive_q
    rng = np.random.default_rng(0)
    picked = refused = 0
    for _ in range(400):
        db, dp = rng.uniform(-0.3, 0.3, 2) * rng.choice([1.0, 0.1, 0.01])
        guess = kin.tree(qa, beta1 + db, phi + dp)
        if kin.warm_checked(qa, guess).status != "mode_change":
            continue
        d = sorted((float(np.linalg.norm(m[pas] - guess[pas])), k) for k, m in enumerate(modes))
        if d[1][0] >= 2.0 * d[0][0]:
            np.testing.assert_allclose(kin.solve(qa, guess), modes[d[0][1]], atol=1e-12)
            picked += 1
        else:
            with pytest.raises(nhh_pin.AmbiguousAssembly) as err:
                kin.solve(qa, guess)
            assert len(err.value.candidates) == len(modes)
            refused += 1
    assert refused >= 100, (picked, refused)  # near a fold the modes are close: mostly refused


def test_fk_errors_name_the_readings_and_what_would_help(device):
    q = device.ik(*NEAR_FOLD[1])
    qa = device.actuated(q)
    shown = re.escape(str(np.round(qa, 6).tolist()))
    with pytest.raises(nhh_pin.AmbiguousAssembly, match=rf"^\d assembly modes fit qa = {shown} in the working mode "
                                                         r".*: give a guess on the wanted mode or a shaft orientation "
                                                         r"measurement \(fk\(qa, shaft_orientation=\.\.\.\)\)$"):
        device.kinematics.solve(qa)
    far = qa + np.array([0.0, 0.0, 0.0, 5.0])  # 5 m of stroke: no assembly
    with pytest.raises(nhh_pin.AssemblyError, match=r"^no assembly of the closed chain at qa = \["):
        device.kinematics.solve(far)
