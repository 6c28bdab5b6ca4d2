"""The safety checks of the README: the wall at a rim singularity, kicks, a fuzz (small)."""

import numpy as np

from nhh_pin.analysis.safety_checks import fuzz, kick_replay, wall_scenario
from nhh_pin.control import SafetySettings


def test_the_readme_wall_renders_through_without_a_spurious_fault(device):
    res = wall_scenario(device, with_imu=True)
    assert res.faults == {} and res.events == 0
    inside = res.penetration > 0
    assert inside.sum() > 500
    assert res.rendered.max() > 0.99 * SafetySettings().max_force  # the 10 N cap is reached inside the wall
    assert np.all(res.rendered <= SafetySettings().max_force + 1e-9)  # the cap holds (the wall's damping adds
    assert np.abs(res.rendered[~inside]).max() < 1e-12  # to k x depth on the way in); nothing outside the wall
    s = res.summary()
    assert s["statuses"].get("fault", 0) == 0 and s["statuses"].get("unhomed", 0) == 0


def test_without_the_imu_the_wall_scenario_loses_the_pose_once_and_renders_nothing_after(device):
    res = wall_scenario(device, with_imu=False)
    assert res.faults == {"pose_lost": 1}
    first = res.status.index("fault")
    assert set(res.status[first + 1:]) == {"unhomed"}
    assert np.all(res.rendered[first + 1:] == 0.0)


def test_no_motor_step_beyond_the_goal_against_stiff_walls(device):
    (soft, stiff) = kick_replay(device, (2e3, 1e6), duration=4.0)
    for r in (soft, stiff):
        assert r.largest_step <= SafetySettings().max_torque_step + 1e-12 <= 0.1
        assert r.faults == {}
        assert r.largest_step_unlimited >= r.largest_step  # the slew limit only ever reduces the steps
    assert stiff.limited_cycles > 0  # and it is exercised


def test_a_small_fuzz_finds_no_unsafe_command(device):
    res = fuzz(device, renderer_calls=1500, loop_calls=1500, seed=3)
    assert res.beyond_limits == 0 and res.non_finite == 0 and res.untyped_errors == 0 and res.steps_beyond_slew == 0
    assert res.typed_errors > 0  # garbage was refused with InputError
