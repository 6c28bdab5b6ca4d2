"""Warm-started forward kinematics closes the loops to round-off along a trajectory.

The reference is the analytic ik (closure residual ~1e-16): along a smooth path sampled with
per-sample steps spread over five decades (1e-7 .. 2e-2 of the path, as a haptic loop sees when the
hand rests or moves fast), each ``fk(actuated(ik(pose)), previous q)`` must give back the pose and
the configuration to round-off. Newton converges quadratically, so a tolerance loosened from 1e-14
to 1e-6 still lands within ~1e-12 -- the bounds below are set between the two (measured: correct
code 5e-16 residual, 2e-15 pose, 4e-15 joints; tolerance 1e-6: 2e-13, 3e-12, 5e-12).
"""

import math

import numpy as np
import pytest

RESIDUAL_BOUND = 2e-14  # [m, rad] ~100 eps at the device's scale (0.1 m, 1 rad)
POSE_BOUND = 1e-13  # [rad, m]
JOINT_BOUND = 1e-13  # [rad, m]


def _trajectory(device, rng, n=300):
    s = np.cumsum(np.geomspace(1e-7, 2e-2, n)[rng.permutation(n)])
    s /= s[-1]
    psi = 0.3 + 2.5 * s
    theta = math.radians(4) + math.radians(12) * np.sin(3 * s) ** 2  # away from the rim singularities
    phi = 0.3 * np.sin(5 * s)
    T = 0.25 + 0.05 * s
    return list(zip(psi, theta, phi, T))


@pytest.mark.parametrize("seed", [0, 1])
def test_warm_started_fk_is_exact_along_a_trajectory(device, seed):
    rng = np.random.default_rng(seed)
    path = _trajectory(device, rng)
    q = device.ik(*path[0])
    worst = {"residual": 0.0, "pose": 0.0, "joints": 0.0}
    for pose in path[1:]:
        q_ref = device.ik(*pose)
        assert device.closure_residual(q_ref) < RESIDUAL_BOUND  # the reference itself is exact
        assert device.parallel_singularity_index(q_ref) > 5e-3  # one assembly mode, well separated
        q = device.fk(device.actuated(q_ref), q)
        p = device.pose(q, check_closure=False)
        place_ref = device.pose(q_ref).placement
        worst["residual"] = max(worst["residual"], device.closure_residual(q))
        worst["pose"] = max(worst["pose"], abs(p.theta - pose[1]), abs(p.phi - pose[2]), abs(p.T - pose[3]),
                            abs(p.psi - pose[0]) * math.sin(pose[1]),
                            float(np.abs(p.placement.translation - place_ref.translation).max()),
                            float(np.abs(p.placement.rotation - place_ref.rotation).max()))
        worst["joints"] = max(worst["joints"], float(np.abs(q - q_ref).max()))
        np.testing.assert_array_equal(device.actuated(q), device.actuated(q_ref))
    assert worst["residual"] < RESIDUAL_BOUND, worst
    assert worst["pose"] < POSE_BOUND, worst
    assert worst["joints"] < JOINT_BOUND, worst
