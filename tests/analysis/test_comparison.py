import math

import numpy as np
import pytest

from nhh_pin import Design
from nhh_pin.analysis.comparison import TrajectoryError, compare, load_trajectory
from nhh_pin.analysis.paper import SPM_TABLES as PAPER_TABLES
from nhh_pin.analysis.spm import SPM, SPMDesign


def test_shipped_gesture_loads_and_stays_in_the_cone():
    traj = load_trajectory()
    assert traj.t.size == 1000 and np.all(np.diff(traj.t) > 0)
    assert traj.theta.max() <= math.radians(26)
    assert traj.phi is not None and traj.T is not None


@pytest.mark.parametrize("text, match", [
    ("time_s,psi_deg\n0,1\n1,2\n", "missing column"),
    ("time_s,psi_deg,theta_deg\n0,1,2\n", "at least two samples"),
    ("time_s,psi_deg,theta_deg\n0,1,2\n1,x,3\n", "expected a number"),
    ("time_s,psi_deg,theta_deg\n0,1,2\n0,1,3\n", "increase strictly"),
    ("time_s,psi_deg,theta_deg\n0,1,2\n1,1,95\n", r"\[0, 90\)"),
    ("time_s,psi_deg,theta_deg\n0,1,2\n1,1,nan\n", "non-finite"),
    ("time_s,psi_grad,theta_deg\n0,1,2\n1,1,3\n", "unit"),
])
def test_malformed_trajectories_raise(tmp_path, text, match):
    p = tmp_path / "g.csv"
    p.write_text(text)
    with pytest.raises(TrajectoryError, match=match):
        load_trajectory(p)


def test_missing_file():
    with pytest.raises(TrajectoryError, match="not found"):
        load_trajectory("/nonexistent/gesture.csv")


def test_user_trajectory_in_radians(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("# mine\ntime_s,psi_rad,theta_rad,T_m\n0,0.1,0.2,0.25\n0.1,0.2,0.3,0.26\n")
    traj = load_trajectory(p)
    np.testing.assert_allclose(traj.theta, [0.2, 0.3])
    np.testing.assert_allclose(traj.T, [0.25, 0.26])
    assert traj.phi is None


def test_comparison_end_to_end():
    traj = load_trajectory()
    for phi in PAPER_TABLES:
        c = compare(Design().geometry, SPM(), traj, math.radians(phi))
        table = c.table()
        for name in ("SPM", "nHH"):
            mx, mn, me, unreachable = table[name]
            assert 0 <= mn <= me <= mx <= 1 and unreachable == 0
    # a trajectory partly out of a device's reach is reported, not skipped
    short = SPM(SPMDesign(alpha1=math.radians(45), alpha2=math.radians(60), beta=math.radians(45),
                          gamma=math.radians(45)))
    c = compare(Design().geometry, short, traj, 0.0)
    assert c.table()["SPM"][3] > 0 and np.all(c.mu_spm[~c.reach_spm] == 0)
