"""The whole bilateral chain in simulation (master dynamics + hand, mapping, slave IK + servo,
tissue): RCM and tracking bounds, clutch, force rendering, limits, delay with passivity, a second arm."""

import numpy as np
import pytest

import nhh_pin
from nhh_pin.control import NORMAL_STATUSES, TrackingSettings
from nhh_pin.teleop.bilateral import MASTER_STATUSES, TeleopConfig, simulate_teleoperation
from nhh_pin.teleop.metrics import phase_masks, summary
from nhh_pin.teleop.scenario import Scenario


def test_rcm_and_tracking_bounds(short_run):
    s = summary(short_run)
    assert s["rcm_max"] <= 0.5e-3  # goal of the issue: 0.5 mm
    assert s["tip_rms_free"] <= 1e-3  # goal: 1 mm RMS in free motion
    assert s["ik_holds"] == 0 and s["watchdog_events"] == 0
    # the slave really moved (not a still target): the tip travelled several mm in free motion
    m = phase_masks(short_run)
    tip = short_run.log["tip"][m["free"]]
    assert np.linalg.norm(np.diff(tip, axis=0), axis=1).sum() > 0.005


def test_limits_never_exceeded(short_run):
    s = summary(short_run)
    assert s["motor_ratio_max"] <= 1.0
    assert s["slave_within_limits"]
    assert s["slave_speed_ratio_max"] <= 1.0


def test_clutch_keeps_the_slave_still_while_the_master_moves(short_run):
    L = short_run.log
    t = L["t"]
    a, b = short_run.scenario.clutch[0]
    held = (t >= a + 0.05) & (t < b)  # after the servo has settled on the held command (10 tau)
    handle_path = np.linalg.norm(np.diff(L["handle"][held], axis=0), axis=1).sum()
    tip_path = np.linalg.norm(np.diff(L["tip"][held], axis=0), axis=1).sum()
    assert handle_path > 0.01  # the master moved more than 10 mm
    assert tip_path < 1e-5  # the slave's tip stayed within 10 um
    assert not L["requested"][held].any()  # and nothing was rendered
    # after the release the slave follows again from where it was held: no jump
    k = np.searchsorted(t, b)
    assert np.linalg.norm(L["target"][k] - L["target"][k - 1]) < 2e-4
    assert np.linalg.norm(np.diff(L["tip"][k:k + 300], axis=0), axis=1).sum() > 1e-3
    assert [e[1] for e in short_run.clutch_events] == ["press", "release"]


def test_contact_force_rendered_within_5_percent(short_run):
    L, cfg = short_run.log, short_run.config
    m = phase_masks(short_run)
    s = m["steady_contact"]
    assert s.sum() > 100
    soft = short_run.tissue.contacts[0]
    # independent of the chain: the tissue's law at the slave's actual tip
    pen = L["penetration"][s].mean()
    assert pen > 0.004
    tip_force = L["tip_force"][s].mean(axis=0)
    assert np.linalg.norm(tip_force) == pytest.approx(soft.stiffness * pen, rel=1e-3)
    summ = summary(short_run)
    assert summ["force_error"] <= 0.05
    # the axial part felt on the master is k_f / k times the tip force along the instrument
    d = L["target_rx"][s].mean(axis=0).reshape(3, 3)[:, 2]
    handle = L["handle"][s].mean(axis=0)
    shaft = handle / np.linalg.norm(handle)
    rendered = L["rendered"][s].mean(axis=0)
    k_f = cfg.scale if cfg.force_scale is None else cfg.force_scale
    assert rendered @ shaft == pytest.approx(-k_f / cfg.scale * (tip_force @ d), rel=0.05)
    # and the master is in equilibrium with the hand: the hand's spring balances the rendered force
    hand = cfg.hand.stiffness * (L["hand_target"][s] - L["handle"][s]).mean(axis=0)
    assert np.linalg.norm(hand + rendered) <= 0.05 * np.linalg.norm(rendered)


DELAYED = Scenario(duration=3.0, clutch=(), contact=(0.5, 3.0), target_penetration=0.02)


@pytest.fixture(scope="module")
def delayed_runs(master):
    out = {}
    for pc in (False, True):
        cfg = TeleopConfig(delay=0.05, passivity=pc, tissue_stiffness=1000.0, obstacle=False)
        out[pc] = simulate_teleoperation(master, cfg, DELAYED)
    return out


def test_delayed_contact_is_stable_with_the_passivity_controller(delayed_runs):
    def late_swing(run):
        L = run.log
        w = (L["t"] > 2.0) & (L["t"] < 2.45)  # the hold, before the push ramps out at 2.5 s
        return np.ptp(np.linalg.norm(L["tip_force"][w], axis=1))

    unstable, stable = delayed_runs[False], delayed_runs[True]
    assert late_swing(unstable) > 5.0  # a sustained oscillation of several newtons
    assert unstable.log["energy"].min() < -0.5  # the delayed channel generated energy
    assert late_swing(stable) < 0.1  # settled
    assert stable.log["pc_damping"].max() > 0  # because the controller acted
    for run in (unstable, stable):
        assert summary(run)["motor_ratio_max"] <= 1.0  # safe either way


def test_a_second_arm_runs(master):
    run = simulate_teleoperation(master, TeleopConfig(robot="ur5"), Scenario(duration=1.5, clutch=(), contact=None))
    s = summary(run)
    assert s["rcm_max"] <= 0.5e-3 and s["tip_rms_free"] <= 1e-3 and s["slave_within_limits"]
    assert run.slave.model.nq == 6


def test_bad_configurations_raise():
    with pytest.raises(nhh_pin.InputError, match="scale"):
        TeleopConfig(scale=0.0)
    with pytest.raises(nhh_pin.InputError, match="scale"):
        TeleopConfig(scale=-2.0)
    with pytest.raises(nhh_pin.InputError, match="ik"):
        TeleopConfig(ik="magic")
    with pytest.raises(nhh_pin.InputError, match="contact"):
        Scenario(duration=2.0, contact=(1.5, 1.8))


NEAR_SINGULAR = Scenario(duration=3.8, clutch=(), contact=None)


@pytest.fixture(scope="module")
def singular_runs(master):
    return {imu: simulate_teleoperation(master, TeleopConfig(imu=imu), NEAR_SINGULAR) for imu in (True, False)}


def test_master_near_singularity_holds_the_slave_and_the_imu_keeps_the_pose(singular_runs):
    """Between 3.1 and 3.7 s the shipped gesture passes near a parallel singularity of the nHH: the
    loop goes "uncertain" (gravity compensation only, nothing rendered) and the slave holds; the
    master's IMU re-establishes the assembly mode after it, so the pose is never lost and the
    slave resumes without a jump."""
    run = singular_runs[True]
    s = summary(run)
    assert s["pose_lost"] == 0 and s["watchdog_events"] == 0 and not s["fault_counts"]
    unc = s["uncertain_stretches"]
    assert unc and unc[0][0] >= 3.1 and unc[-1][1] <= 3.7 and s["uncertain_time"] > 0.1
    L = run.log
    t = L["t"]
    # near the singularity the estimated index is below the tracker's threshold: that is the stretch
    inside = (t >= unc[0][0]) & (t < unc[0][1])
    assert L["singularity_index"][inside].min() < TrackingSettings().uncertain_below
    assert run.hold_events[0][1] == "hold (uncertain)" and run.hold_events[-1][1] == "resume"
    off = L["coupled"] == 0
    assert off.any() and not L["requested"][off].any() and not L["wanted"][off].any()  # nothing rendered
    # cycles decoupled for the last 50 ms (10 servo time constants): the slave holds still
    settled = np.convolve(off.astype(float), np.ones(50), mode="full")[: t.size] >= 50
    assert settled.sum() > 50
    step = np.linalg.norm(np.diff(L["tip"], axis=0), axis=1)
    assert step[settled[1:]].max() < 1e-6
    assert s["rcm_max"] <= 0.5e-3 and s["tip_max_free"] < 2e-3  # and resumes without a jump
    assert np.abs(np.diff(L["target"], axis=0)).max() < 1e-3
    # back in normal operation at the end, rendering again
    assert set(L["master_status"][t > unc[-1][1] + 0.05].astype(int)) <= {MASTER_STATUSES.index(k) for k in
                                                                            NORMAL_STATUSES}
    assert s["motor_ratio_max"] <= 1.0


def test_without_the_imu_the_master_loses_the_pose_and_the_slave_stays_held(singular_runs):
    """The same gesture with no IMU on the master: leaving the near-singular stretch, the encoders
    alone cannot tell the assembly mode, the loop loses the pose (unhomed until homed again) and
    the slave holds to the end."""
    run = singular_runs[False]
    s = summary(run)
    assert s["pose_lost"] >= 1 and {e.kind for e in run.events} == {"pose_lost"}
    L = run.log
    lost = next(e.t for e in run.events if e.kind == "pose_lost")
    after = L["t"] > lost
    assert not L["coupled"][after].any() and not L["wanted"][after].any()
    assert not L["motor"][L["t"] > lost + 0.1].any()  # unhomed: zero torque (after the slew limit's ramp down)
    assert run.hold_events[-1][1].startswith("hold")
    assert s["motor_ratio_max"] <= 1.0 and s["slave_within_limits"]
