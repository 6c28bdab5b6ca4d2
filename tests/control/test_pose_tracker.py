"""PoseTracker's own logic with fake kinematics (the real device's tracking is in test_tracking.py):
what it holds when the IMU cannot tell the modes apart, the reasons it gives, and its attempt clock."""

import numpy as np
import pytest

from nhh_pin import AmbiguousAssembly, AssemblyError
from nhh_pin.control.tracking import PoseTracker, TrackingSettings
from nhh_pin.kinematics import ModeSelection, WarmResult, parse_shaft_orientation

QA = np.zeros(4)
MEASURED = parse_shaft_orientation(np.eye(3))


class FakeKinematics:
    """Answers select_by_orientation with a fixed outcome and records the thresholds it was given."""

    def __init__(self, outcome):
        self.outcome, self.calls = outcome, []

    def select_by_orientation(self, qa, measured, tolerance, separation):
        self.calls.append((tolerance, separation))
        if isinstance(self.outcome, Exception):
            raise self.outcome
        return self.outcome

    def warm_checked(self, qa, q, max_step):
        raise AssertionError("not used")


def test_an_ambiguous_measurement_holds_the_nearest_candidate_provisionally():
    candidates = [np.full(3, 1.0), np.full(3, 2.0), np.full(3, 3.0)]
    exc = AmbiguousAssembly("two modes too close", candidates, [0.03, 0.01, 0.02])
    settings = TrackingSettings(imu_tolerance=0.04, imu_separation=0.08)
    kin = FakeKinematics(exc)
    tracker = PoseTracker(kin, settings)
    sel, why = tracker.establish(QA, MEASURED, 0.0)
    assert sel is None and why == "ambiguous: two modes too close"
    np.testing.assert_array_equal(tracker.provisional, candidates[1])  # nearest the measurement
    assert kin.calls == [(0.04, 0.08)]


def test_no_candidate_or_no_errors_clears_the_provisional_pose():
    tracker = PoseTracker(FakeKinematics(AmbiguousAssembly("x", [np.ones(3)], [0.02])), TrackingSettings())
    tracker.establish(QA, MEASURED, 0.0)
    assert tracker.provisional is not None
    for exc in (AmbiguousAssembly("y", [], []), AmbiguousAssembly("z", [np.ones(3)], [])):
        tracker.kinematics = FakeKinematics(exc)
        assert tracker.establish(QA, MEASURED, 1.0) == (None, f"ambiguous: {exc}")
        assert tracker.provisional is None


def test_a_disagreeing_sensor_is_named_and_a_clear_choice_is_taken():
    tracker = PoseTracker(FakeKinematics(AssemblyError("sensors disagree by 9 deg")), TrackingSettings())
    tracker.provisional = np.ones(3)
    assert tracker.establish(QA, MEASURED, 0.0) == (None, "sensors disagree by 9 deg")
    assert tracker.provisional is None
    choice = ModeSelection(np.ones(3), 0.001, 0.5, 2)
    tracker.kinematics = FakeKinematics(choice)
    assert tracker.establish(QA, MEASURED, 0.0) == (choice, "ok")


def test_attempts_are_due_once_per_period_from_the_last_one():
    tracker = PoseTracker(FakeKinematics(AssemblyError("no")), TrackingSettings(reestablish_period=0.05))
    assert tracker.may_attempt(-1e9)  # never attempted
    tracker.establish(QA, MEASURED, 0.0)
    assert not tracker.may_attempt(0.0) and not tracker.may_attempt(0.049999)
    assert tracker.may_attempt(0.05)  # exactly one period later


@pytest.mark.parametrize("status, reason", [
    ("no_convergence", "the warm step did not converge within 0.1 rad"),
    ("mode_change", "the warm step would change the assembly mode"),
    ("limits", "the warm step leaves the joint limits"),
])
def test_each_refused_warm_step_gives_its_reason(status, reason):
    steps = []

    def warm(qa, q, max_step):
        steps.append(max_step)
        return WarmResult(None, status, 0.0)

    tracker = PoseTracker(FakeKinematics(None), TrackingSettings(max_step=0.1), warm=warm)
    assert tracker.warm(QA) == (None, "unhomed")  # nothing to step from
    tracker.start(np.zeros(3))
    assert tracker.status == "tracking"
    assert tracker.warm(QA) == (None, reason)
    assert steps == [0.1]
    tracker.lose()
    assert (tracker.status, tracker.q) == ("unhomed", None)


def test_an_accepted_warm_step_returns_its_configuration():
    q_new = np.array([0.1, 0.2, 0.3])
    tracker = PoseTracker(FakeKinematics(None), TrackingSettings(), warm=lambda qa, q, s: WarmResult(q_new, "ok", 1.0))
    tracker.start([0.0, 0.0, 0.0])
    q, why = tracker.warm(QA)
    assert why == "ok" and q is q_new
