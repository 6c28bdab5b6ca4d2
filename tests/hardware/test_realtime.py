"""The real-time runner: deadline statistics on a synthetic clock, GC state, zero command when a cycle raises."""

import gc
import os

import numpy as np
import pytest

from nhh_pin.control import HapticLoop, Spring
from nhh_pin.errors import InputError, NhhError
from nhh_pin.hardware import (
    PHASES,
    DeployedLoop,
    Encoders,
    MockDriver,
    MotorDrive,
    Reading,
    RealtimeRunner,
    ReplayDriver,
    RunnerError,
)


class FakeClock:
    """A clock that advances only when told to (sleep, a cycle's work) and by 1 ns per reading."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        self.now += 1e-9
        return self.now

    def sleep(self, dt):
        assert dt >= 0
        self.now += dt


class Scripted:
    """A cycle that takes ``durations[k]`` [s] of the fake clock: 10 % reading, 80 % stepping, 10 % writing."""

    def __init__(self, clock, durations):
        self.clock, self.durations, self.k = clock, durations, 0
        self.gc_enabled = []

    def cycle(self, driver):
        d = self.durations[self.k]
        self.k += 1
        self.clock.now += 0.1 * d
        driver.read()
        self.clock.now += 0.8 * d
        driver.write(np.ones(4))
        self.clock.now += 0.1 * d
        self.gc_enabled.append(gc.isenabled())
        return np.zeros(4)


def _replay():
    return ReplayDriver(np.zeros((10, 4), dtype=np.int64))


def test_deadline_statistics_of_a_synthetic_slow_step():
    clock = FakeClock()
    period = 1e-3
    durations = [2e-4] * 20
    durations[5] = 2.5e-3  # ends 1.5 ms after the next cycle was due: one miss, one slot skipped
    durations[12] = 1.05e-3  # just over a period: a miss, the next cycle starts 50 us late
    loop = Scripted(clock, durations)
    runner = RealtimeRunner(loop, _replay(), rate_hz=1.0 / period, spin=2e-4, clock=clock, sleep=clock.sleep)
    stats = runner.run(cycles=20)
    assert stats.cycles == 20 and stats.error is None
    missed = np.flatnonzero(stats.missed)
    assert missed.tolist() == [5, 12]
    assert stats.skipped == 1
    # due times: 0, 1, ..., 6 ms then one slot skipped (7 ms), ... the 20 cycles end at 20 ms
    np.testing.assert_allclose(stats.due[:6], np.arange(6) * period, atol=1e-12)
    np.testing.assert_allclose(stats.due[6:], (np.arange(6, 20) + 1) * period, atol=1e-12)
    jitter = stats.jitter
    assert abs(jitter[6] - 0.5e-3) < 1e-6  # cycle 6 starts at 7.5 ms, due at 7 ms
    assert abs(jitter[13] - 0.05e-3) < 1e-6  # cycle 13 starts at 14.05 ms, due at 14 ms
    others = np.delete(jitter, [6, 13])
    assert others.max() < 1e-6 and others.min() >= 0.0
    np.testing.assert_allclose(stats.cycle_time, durations, atol=1e-6)
    k, late, phase = stats.longest_stall()
    assert k == 5 and abs(late - 2.5e-3) < 1e-6 and phase == "step"
    ph = stats.phases()
    assert ph.shape == (20, len(PHASES))
    np.testing.assert_allclose(ph[5, 1:], [0.25e-3, 2.0e-3, 0.25e-3], atol=1e-6)
    s = stats.summary()
    assert s["missed"] == 2 and s["skipped"] == 1 and abs(s["cycle_max"] - 2.5e-3) < 1e-6
    counts, edges = stats.histogram(bins=10)
    assert counts.sum() == 20 and counts[-1] == 2 and edges[-1] == pytest.approx(period)
    text = stats.report()
    assert "2 missed deadlines" in text and "'step'" in text
    assert stats.missed_by_phase() == {"wake": 0, "read": 0, "step": 2, "write": 0}


def test_the_runner_sleeps_then_spins_and_never_starts_early():
    clock = FakeClock()
    sleeps = []

    def sleep(dt):
        sleeps.append(dt)
        clock.sleep(dt)

    loop = Scripted(clock, [1e-4] * 50)
    stats = RealtimeRunner(loop, _replay(), rate_hz=2000.0, spin=1e-4, clock=clock, sleep=sleep).run(cycles=50)
    assert stats.jitter.min() >= 0.0 and stats.missed.sum() == 0
    assert len(sleeps) >= 49 and max(sleeps) <= 5e-4 - 1e-4 + 1e-9


@pytest.mark.parametrize("enabled", [True, False])
def test_gc_is_frozen_and_disabled_while_running_and_restored_after(enabled):
    was = gc.isenabled()
    try:
        gc.enable() if enabled else gc.disable()
        clock = FakeClock()
        loop = Scripted(clock, [1e-4] * 5)
        stats = RealtimeRunner(loop, _replay(), rate_hz=1000.0, clock=clock, sleep=clock.sleep).run(cycles=5)
        assert loop.gc_enabled == [False] * 5
        assert gc.isenabled() is enabled
        assert gc.get_freeze_count() == 0
        assert any("GC" in n for n in stats.notes)
    finally:
        gc.enable() if was else gc.disable()


def test_gc_is_restored_after_a_cycle_raises():
    was = gc.isenabled()
    gc.enable()
    try:
        driver = MockDriver([])
        with pytest.raises(RunnerError):
            RealtimeRunner(DeployedLoopLike(), driver, rate_hz=1000.0).run(cycles=3)
        assert gc.isenabled() and gc.get_freeze_count() == 0
    finally:
        gc.enable() if was else gc.disable()


class DeployedLoopLike:
    """Reads (which raises when the script is exhausted) and writes a constant current."""

    def cycle(self, driver):
        driver.read()
        driver.write(np.full(4, 2.0))
        return np.ones(4)


def test_a_cycle_that_raises_stops_the_runner_with_the_motors_at_zero(device):
    q0 = device.home()
    loop = HapticLoop(device, Spring(target_position=device.pose(q0).placement.translation + [0.01, 0.0, 0.0]))
    enc = Encoders.for_device(device).calibrated(np.zeros(4), device.actuated(q0))
    counts = enc.to_counts(device.actuated(q0))
    readings = [Reading(counts, None, 1e-3 * k) for k in range(30)]
    driver = MockDriver(readings)  # raises NhhError on the 31st read
    dl = DeployedLoop(loop, enc, MotorDrive())
    loop.start(q0)
    with pytest.raises(RunnerError) as info:
        RealtimeRunner(dl, driver, rate_hz=2000.0).run(cycles=100)
    stats = info.value.stats
    assert stats.cycles == 30 and "NhhError" in stats.error
    assert isinstance(info.value.__cause__, NhhError)
    assert len(driver.written) == 31 and np.any(driver.written[-2] != 0)  # the spring pulled until then
    np.testing.assert_array_equal(driver.written[-1], np.zeros(4))
    # the loop knows: its next command slews from the zero the motors have, not from the last one
    np.testing.assert_array_equal(loop.command, np.zeros(4))
    tau = loop.step(device.actuated(q0), 0.031)
    assert np.abs(tau).max() <= loop.safety.max_torque_step + 1e-15


def test_a_stop_asked_for_before_the_run_ends_it_at_once():
    clock = FakeClock()
    runner = RealtimeRunner(Scripted(clock, [1e-4] * 10), _replay(), rate_hz=1000.0, clock=clock, sleep=clock.sleep)
    runner.stop()
    assert runner.run(cycles=10).cycles == 0
    assert runner.run(cycles=10).cycles == 10  # the stop was spent


def test_a_step_raising_inside_the_loop_also_commands_zero():
    class Exploding:
        def __init__(self):
            self.k = 0

        def cycle(self, driver):
            driver.read()
            self.k += 1
            if self.k == 4:
                raise RuntimeError("controller bug")
            driver.write(np.full(4, 1.5))
            return np.zeros(4)

    driver = _replay()
    with pytest.raises(RunnerError, match="controller bug") as info:
        RealtimeRunner(Exploding(), driver, rate_hz=5000.0).run(cycles=10)
    assert info.value.stats.cycles == 3
    np.testing.assert_array_equal(driver.last, np.zeros(4))


def test_a_real_run_of_the_deployed_loop_on_a_replay_driver(device):
    """No timing assertion: the run completes, commands stay finite and within the drive's limit."""
    affinity = os.sched_getaffinity(0)
    q0 = device.home()
    enc = Encoders.for_device(device).calibrated(np.zeros(4), device.actuated(q0))
    counts = np.array([enc.to_counts(device.actuated(q0))] * 50)
    loop = HapticLoop(device, Spring(target_position=device.pose(q0).placement.translation + [0.005, 0.0, 0.0]))
    loop.start(q0)
    driver = ReplayDriver(counts)
    runner = RealtimeRunner(DeployedLoop(loop, enc, MotorDrive()), driver, rate_hz=1000.0, cpu=0)
    stats = runner.run(duration=0.05)
    assert stats.cycles == 50 and driver.writes == 50
    assert np.isfinite(driver.currents).all() and np.abs(driver.currents).max() <= 8.0
    assert np.all(np.diff(stats.due) > 0) and np.all(stats.end >= stats.start)
    assert any("CPU 0" in n or "affinity" in n for n in stats.notes)
    assert os.sched_getaffinity(0) == affinity


def test_sched_fifo_is_optional_and_restored():
    before = os.sched_getscheduler(0)
    clock = FakeClock()
    stats = RealtimeRunner(Scripted(clock, [1e-4] * 3), _replay(), rate_hz=1000.0, fifo_priority=10, clock=clock,
                           sleep=clock.sleep).run(cycles=3)
    assert any("SCHED_FIFO" in n for n in stats.notes)  # applied or refused, the run went on
    assert os.sched_getscheduler(0) == before


def test_bad_arguments_are_typed_errors(device):
    with pytest.raises(InputError):
        RealtimeRunner(object(), _replay())
    with pytest.raises(InputError):
        RealtimeRunner(DeployedLoopLike(), object())
    for kw in ({"rate_hz": 0}, {"rate_hz": float("nan")}, {"spin": -1.0}, {"fifo_priority": 0}, {"cpu": -1},
               {"rate_hz": True}):
        with pytest.raises(InputError):
            RealtimeRunner(DeployedLoopLike(), _replay(), **kw)
    runner = RealtimeRunner(DeployedLoopLike(), _replay())
    for kw in ({}, {"duration": 0.0}, {"cycles": 0}, {"duration": float("inf")}):
        with pytest.raises(InputError):
            runner.run(**kw)
    with pytest.raises(NhhError):
        ReplayDriver(np.zeros((3, 3), dtype=np.int64))


def test_the_readme_real_time_example_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    start = text.index("## Real-time")
    section = text[start:text.index("\n## ", start + 1)]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks
    namespace: dict = {}
    for code in blocks:
        exec(compile(code, "README Real-time", "exec"), namespace)  # noqa: S102 - the README's own example
    assert namespace["stats"].cycles == 100
    assert "missed deadlines" in capsys.readouterr().out
