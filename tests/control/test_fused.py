"""The fused normal cycle (nhh_pin.control.fused): all or nothing, the Python path's results, each box QP.

The compiled loop tries every tracked cycle in one compiled call; the Python path (``compiled=False``) never
does. Every test compares the two, cycle by cycle, and checks that the fused path was the one that ran.
"""

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from helpers import still_environment

import nhh_pin.control.loop as loop_module
from nhh_pin.control import BoxLeastSquares, HapticLoop, SafetySettings, VirtualWall, WrenchRenderer
from nhh_pin.control.exact_qp import ExactBoxQP
from nhh_pin.control.fused import SENSE_CODES
from nhh_pin.control.osqp_embedded import EmbeddedBoxQP

DT = 1e-3
POSE = (0.3, math.radians(10), 0.0, 0.28)


def _stream(device, n=1500):
    """A gesture around POSE at 1 kHz: time stamps and readings."""
    t = np.arange(n) * DT
    poses = np.stack([POSE[0] + 0.6 * np.sin(2 * np.pi * 0.4 * t), POSE[1] + 0.1 * np.sin(2 * np.pi * 0.3 * t),
                      0.3 * np.sin(2 * np.pi * 0.5 * t), POSE[3] + 0.02 * np.sin(2 * np.pi * 0.6 * t)], axis=1)
    return t, np.array([device.actuated(device.ik(*p)) for p in poses])


def _wall(device):
    p0 = device.pose(device.ik(*POSE)).placement.translation
    return lambda: VirtualWall(point=p0 + [0.004, 0.0, 0.0], normal=[1.0, 0.0, 0.0], stiffness=5000.0, damping=5.0)


def _pair(device, env, qp_factory=None, **safety):
    loops = []
    for compiled in (False, True):
        renderer = None if qp_factory is None else WrenchRenderer(device, qp=qp_factory())
        loop = HapticLoop(device, env(), SafetySettings(max_force=200.0, ramp_time=0.01, **safety), compiled=compiled,
                          renderer=renderer)
        loop.start(device.ik(*POSE))
        loops.append(loop)
    return loops


def _run(loops, t, qa):
    statuses = []
    for tk, qk in zip(t, qa, strict=True):
        a, b = (loop.step(qk, tk) for loop in loops)
        assert loops[0].status == loops[1].status, (tk, loops[0].status, loops[1].status)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
        statuses.append(loops[1].status)
    assert [(e.kind, e.message) for e in loops[0].events] == [(e.kind, e.message) for e in loops[1].events]
    assert loops[0].cycles == loops[1].cycles
    return statuses


@pytest.mark.parametrize("qp", ["embedded", "exact", "python_api"])
def test_each_box_qp_renders_on_the_fused_path_as_on_the_python_path(device, qp):
    """Saturated cycles solved in compiled code (embedded OSQP called from it, or the exact solver), or by the
    renderer's own path (OSQP's Python API): the Python path's torques, statuses and solver counters."""
    factory = {"embedded": EmbeddedBoxQP, "exact": ExactBoxQP, "python_api": lambda: BoxLeastSquares(4)}[qp]
    loops = _pair(device, _wall(device), factory)
    t, qa = _stream(device)
    statuses = _run(loops, t, qa)
    fused = loops[1].fused
    assert "qp" in statuses and "exact" in statuses
    assert fused["run"] == len(t) - 1 and loops[0].fused == {}  # every cycle after the first (no rate before it)
    rendered_here = fused["render"]
    if qp == "python_api":  # the saturated ones through the renderer's own path
        assert rendered_here == statuses[1:].count("exact")
    else:
        assert rendered_here == len(t) - 1
    a, b = (loop.renderer.qp for loop in loops)
    assert a.resets == b.resets
    if qp == "embedded":
        assert a.polished == b.polished > 0


def test_a_generated_solver_that_does_not_solve_falls_back_as_on_the_python_path(device):
    """One OSQP iteration: not solved; the renderer's fallback from the fused path's result, and the counters."""
    loops = _pair(device, _wall(device), lambda: EmbeddedBoxQP(max_iter=1))
    t, qa = _stream(device)
    statuses = _run(loops, t, qa)
    assert "fallback" in statuses
    a, b = (loop.renderer.qp for loop in loops)
    assert a.resets == b.resets > 0 and a.polished == b.polished == 0


def _faulty_stream(device):
    t, qa = _stream(device, 1400)
    stream = [(tk, qk.copy()) for tk, qk in zip(t, qa, strict=True)]
    stream[200] = (stream[200][0], np.full(4, np.nan))  # a reading
    stream[400] = (stream[400][0] + 0.02, stream[400][1])  # the clock (late)
    stream[600] = (stream[599][0], stream[600][1])  # the clock (a repeated stamp)
    stream[800] = (stream[800][0], stream[800][1] + [0.0, 0.0, 0.0, 0.004])  # an impossible step
    for k in range(1000, 1300):  # too fast: 20 m/s^2 along the shaft for 40 ms, then the offset it reached
        j = min(k - 999, 40)
        stream[k] = (stream[k][0], stream[k][1] + [0.0, 0.0, 0.0, 1e-5 * j * j])
    stream[1300] = (stream[1300][0], stream[1300][1] + [0.8, 0.0, 0.0, 0.0])  # no warm step (the pose is lost)
    return stream


def test_a_cycle_it_leaves_is_untouched_and_run_by_the_stages(device, monkeypatch):
    """Every exit of sense_normal leaves the loop's state arrays as they were, and the stages then give the
    Python path's outcome; the exits are counted by name."""
    real = loop_module.sense_normal
    exits = []

    def checked(*args):
        state = [np.array(a, copy=True) for a in args[23:28]]  # still_since, rate_at_change, stop_fit, rates, twist
        out = real(*args)
        if out[0]:
            exits.append(SENSE_CODES[out[0]])
            for before, after in zip(state, args[23:28], strict=True):
                np.testing.assert_array_equal(after, before)
        return out

    monkeypatch.setattr(loop_module, "sense_normal", checked)
    loops = _pair(device, _wall(device), max_speed=0.25, speed_limit=0.1)
    stream = _faulty_stream(device)
    _run(loops, [s[0] for s in stream], [s[1] for s in stream])
    assert {"reading", "clock", "jump", "speed", "warm_step"} <= set(exits), exits
    fused = loops[1].fused
    for name in ("reading", "clock", "jump", "speed", "warm_step"):
        assert fused[name] == exits.count(name)
    assert fused["stages"] > 0  # after the pose was lost (and the faults' recoveries)
    kinds = {e.kind for e in loops[1].events}
    assert {"non_finite_encoder", "clock", "encoder_jump", "overspeed", "pose_lost"} <= kinds, kinds


def test_frozen_readings_and_a_fault_clearing_take_the_stages_tail(device):
    """A reading still for the frozen time, and the cycles of a fault clearing: the stages render them."""
    loops = _pair(device, still_environment)
    qa = device.actuated(device.ik(*POSE))
    t = np.arange(120) * DT
    readings = [qa + [1e-4 * min(k, 60), 0.0, 0.0, 0.0] for k in range(120)]  # theta1 moves, then holds still
    _run(loops, t, readings)
    assert loops[1].fused["run"] > 100 and loops[1].fused["render"] < loops[1].fused["run"]


def test_the_fused_functions_run_uncompiled_as_compiled(device):
    """Under NUMBA_DISABLE_JIT=1 (how mutation testing runs them): the same torques (the C solver by ctypes)."""
    code = textwrap.dedent("""
        import math, numpy as np, nhh_pin
        from nhh_pin.control import HapticLoop, SafetySettings, VirtualWall
        dev = nhh_pin.load()
        pose = (0.3, math.radians(10), 0.0, 0.28)
        p0 = dev.pose(dev.ik(*pose)).placement.translation
        loop = HapticLoop(dev, VirtualWall(point=p0 + [0.004, 0, 0], normal=[1.0, 0, 0], stiffness=5000.0),
                          SafetySettings(max_force=200.0, ramp_time=0.01))
        loop.start(dev.ik(*pose))
        out = []
        for k in range(60):
            p = (pose[0] + 0.3 * k / 60, pose[1], 0.0, pose[3] - 0.01 * k / 60)
            out.append(loop.step(dev.actuated(dev.ik(*p)), k * 1e-3))
        print(repr(np.array(out).tolist()), loop.fused["render"], type(loop.renderer.qp).__name__)
    """)
    runs = []
    for disable in ("1", "0"):
        env = {**os.environ, "NUMBA_DISABLE_JIT": disable}
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600,
                             check=False)
        assert res.returncode == 0, res.stderr[-3000:]
        torques, rendered, solver = res.stdout.strip().rsplit(" ", 2)
        runs.append((np.array(eval(torques)), int(rendered), solver))  # noqa: S307 - our own repr of floats
    (a, ra, sa), (b, rb, sb) = runs
    assert sa == sb == "EmbeddedBoxQP" and ra == rb == 59
    assert np.abs(a).max() > 0.1
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("stamp", [math.inf, 0.02], ids=["infinite", "late"])
def test_a_refused_stamp_keeps_the_frozen_encoder_bookkeeping(device, stamp):
    """A sample refused for its stamp must not change the stillness bookkeeping (found by review: the fused path
    trimmed it with the bad stamp, and a dead encoder after it went unnoticed)."""
    loops = _pair(device, still_environment)
    qa0 = device.actuated(device.ik(*POSE))
    t, readings = [], []
    for k in range(200):
        tk = k * DT
        if k == 100:
            tk = stamp if math.isinf(stamp) else tk + stamp
        t.append(tk)
        readings.append(qa0 + [1e-3 * min(k, 104), 0.0, 0.0, 0.0])  # 1 rad/s, then the reading stops dead
    _run(loops, t, readings)
    assert any(e.kind == "frozen_encoder" and "right after moving at 1 rad/s" in e.message for e in loops[1].events)


def test_profiling_every_kind_of_fused_cycle(device):
    """profile=True through the fused path, its stages' tail (frozen readings, another renderer, a fault clearing)
    and the renderer's own path: no exception (found by review), the same outcome, a time for every stage."""

    class Halving(WrenchRenderer):
        def command(self, terms, F):
            return super().command(terms, 0.5 * np.asarray(F))

    for renderer in (None, "halving"):
        loops = []
        for compiled in (False, True):
            r = Halving(device) if renderer else None
            loop = HapticLoop(device, _wall(device)(), SafetySettings(max_force=200.0, ramp_time=0.01), profile=True,
                              compiled=compiled, renderer=r)
            loop.start(device.ik(*POSE))
            loops.append(loop)
        stream = _faulty_stream(device)[:1290]
        stream += [(stream[-1][0] + DT * (k + 1), stream[-1][1]) for k in range(60)]  # held still
        _run(loops, [s[0] for s in stream], [s[1] for s in stream])
        times = loops[1].stage_times
        assert len(times["total"]) > 1000 and all(len(times[k]) == len(times["total"]) for k in times)


def test_a_solver_of_another_size_takes_the_renderers_own_path(device):
    """An EmbeddedBoxQP of 3 variables behind the 4-motor renderer: never called with the 4-variable problem
    from compiled code (found by review: it wrote past its buffers); the renderer's own path, as on the Python path."""
    loops = _pair(device, _wall(device), lambda: EmbeddedBoxQP(3))
    t, qa = _stream(device)
    statuses = _run(loops, t, qa)
    assert "fallback" in statuses and loops[1].fused["run"] == len(t) - 1


def test_replaced_settings_and_numpy_stamps_as_on_the_python_path(device):
    """Tracking settings replaced after construction are the fused path's too; a numpy stamp is a float in the
    handle state (both found by review)."""
    from nhh_pin.control import TrackingSettings

    loops = _pair(device, _wall(device))
    t, qa = _stream(device, 300)
    _run(loops, t[:100], qa[:100])
    for loop in loops:
        loop.tracker.settings = TrackingSettings(max_step=1e-4)  # a much tighter warm-step bound
    _run(loops, t[100:], qa[100:])
    assert loops[1].fault is not None and loops[1].fault.kind == "pose_lost"
    assert all(type(loop.state.t) is float for loop in loops)


def test_no_cycle_compiles_a_new_variant_of_a_compiled_function():
    """Every numba function the loop calls is compiled (or loaded) when the loop is built, for the arrays a cycle
    passes (writable or read-only): no cycle compiles one (seconds) or loads one (milliseconds) in the middle of
    the haptic loop (found by review: read-only arrays made new variants; a held pose's rates another). Every box
    QP, faults, frozen readings, profiling, and an IMU through a near-singular zone (held and re-established
    poses). In a fresh process, so that no other test has compiled the variants first."""
    code = textwrap.dedent("""
        import importlib, math, pkgutil, sys
        import numpy as np
        sys.path.insert(0, "tests")
        import nhh_pin
        from numba.core.registry import CPUDispatcher
        from control.test_fused import _faulty_stream, _stream, POSE, DT
        from helpers import still_environment
        from nhh_pin.control import BoxLeastSquares, HapticLoop, SafetySettings, VirtualWall, WrenchRenderer
        from nhh_pin.control.exact_qp import ExactBoxQP
        from nhh_pin.control.osqp_embedded import EmbeddedBoxQP
        dev = nhh_pin.load()
        dispatchers = []
        for m in pkgutil.walk_packages(nhh_pin.__path__, "nhh_pin."):
            for v in vars(importlib.import_module(m.name)).values():
                if isinstance(v, CPUDispatcher):
                    dispatchers.append(v)
        p0 = dev.pose(dev.ik(*POSE)).placement.translation
        loops = []
        for qp in (None, ExactBoxQP(), BoxLeastSquares(4), EmbeddedBoxQP(max_iter=1)):
            for env in (VirtualWall(point=p0 + [0.004, 0, 0], normal=[1.0, 0, 0], stiffness=5000.0),
                        still_environment()):
                for profile in (False, True):
                    loop = HapticLoop(dev, env, SafetySettings(max_force=200.0, ramp_time=0.01, max_speed=0.25,
                                                               speed_limit=0.1), profile=profile,
                                      renderer=None if qp is None else WrenchRenderer(dev, qp=qp))
                    loop.start(dev.ik(*POSE))
                    loops.append(loop)
        stream = _faulty_stream(dev)[:1290]
        stream += [(stream[-1][0] + DT * (k + 1), stream[-1][1]) for k in range(60)]  # held still: frozen readings
        from nhh_pin.analysis.pose_sensing import workspace_path
        from nhh_pin.hardware import SimulatedIMU
        from nhh_pin.control import Spring
        tw, poses = workspace_path(dev, duration=1.5)  # through a near-singular zone, an IMU sample every 5 cycles
        qs = [dev.ik(*p) for p in poses]
        imu = SimulatedIMU(seed=3)
        imus = [imu.measure(dev.kinematics.shaft_rotation(q)) if k % 5 == 0 else None for k, q in enumerate(qs)]
        held = HapticLoop(dev, Spring(target_position=dev.pose(qs[0]).placement.translation + [0.01, 0, 0],
                                      stiffness=3000.0, damping=2.0), SafetySettings(max_force=200.0))
        held.start(qs[0])
        before = {id(d): len(d.signatures) for d in dispatchers}
        for loop in loops:
            for t, qa in stream:
                loop.step(qa, t)
        for k, q in enumerate(qs):
            held.step(dev.actuated(q), float(tw[k]), imus[k])
        assert held.cycles["held"] > 0 and held.cycles["uncertain"] > 0, held.cycles
        new = [d.__name__ for d in dispatchers if len(d.signatures) != before[id(d)]]
        print("new:", new, sum(loop.fused["run"] for loop in loops))
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900, check=False,
                         cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    assert res.returncode == 0, res.stderr[-3000:]
    line = res.stdout.strip().splitlines()[-1]
    assert line.startswith("new: [] ") and int(line.split()[-1]) > 10000, line


class _FlakyWall:
    """The bench wall, except on some cycles (fixed by the cycle's index and the seed, about 1 % of them): NaN,
    an exception, a huge or a strong wrench."""

    def __init__(self, device, seed):
        p0 = device.pose(device.ik(*POSE)).placement.translation  # 10 mm inside at the start: saturating at once
        self.wall, self.seed = VirtualWall(point=p0 + [0.01, 0.0, 0.0], normal=[1.0, 0.0, 0.0], stiffness=5000.0), seed

    def wrench(self, state):
        F = np.asarray(self.wall.wrench(state), dtype=float)
        h = (round(state.t * 1e3) * 761 + self.seed * 7919) % 1000  # (761 is prime to 1000: every residue comes)
        if h < 3:
            return np.full(6, np.nan)
        if h < 5:
            raise RuntimeError("a flaky environment")
        if h < 8:
            return F * 1e160
        return F * 1e7 if h < 12 else F


def _glitchy_stream(device, seed, n=1200):
    """The gesture with 3 to 11 glitches drawn by ``seed``: bad readings, stamps (late, repeated, early, far,
    infinite), impossible steps, frozen readings, an IMU sample, a burst of acceleration."""
    rng = np.random.default_rng(seed)
    t, qa = _stream(device, n)
    s = [[qa[k].copy(), float(t[k]), None] for k in range(n)]
    for _ in range(int(rng.integers(3, 12))):
        k, kind = int(rng.integers(20, n - 5)), int(rng.integers(0, 11))
        if kind == 0:
            s[k][0] = np.full(4, np.nan)
        elif kind in (1, 2, 3, 4):
            s[k][1] = (s[k][1] + 0.02, s[k - 1][1], s[k][1] - 5e-4, math.inf)[kind - 1]
        elif kind == 5:
            s[k][0] = s[k][0] + [0.0, 0.0, 0.0, 0.004]
        elif kind == 6:
            for j in range(k, min(n, k + 60)):
                s[j][0] = s[k][0].copy()
        elif kind == 7:
            for j in range(k, min(n, k + 60)):
                s[j][0][3] = s[k][0][3]
        elif kind == 8:
            s[k][2] = device.kinematics.shaft_rotation(device.ik(*POSE))
        elif kind == 9:
            for j in range(k, min(n, k + 30)):
                s[j][0] = s[j][0] + [0.0, 0.0, 0.0, 1e-5 * (j - k) ** 2]
        else:
            s[k][1] += 5.0
    return s


@pytest.mark.parametrize("seed", range(6))
def test_glitchy_streams_and_a_flaky_environment_as_on_the_python_path(device, seed):
    """Differential fuzzing (after the review's fuzzer): every cycle's torques and status, then the events, the
    counters and the solver's, equal on both paths; never an exception out of step."""
    loops = []
    for compiled in (False, True):
        loop = HapticLoop(device, _FlakyWall(device, seed), SafetySettings(max_force=200.0, ramp_time=0.01,
                                                                          max_speed=0.6, speed_limit=0.3),
                          compiled=compiled, renderer=WrenchRenderer(device, qp=EmbeddedBoxQP(max_iter=(3, 4000)[seed % 2])))
        loop.start(device.ik(*POSE))
        loops.append(loop)
    for qa, t, imu in _glitchy_stream(device, seed):
        a, b = (loop.step(qa.copy(), t, imu) for loop in loops)
        assert loops[0].status == loops[1].status, (t, loops[0].status, loops[1].status)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    assert [(e.kind, e.message) for e in loops[0].events] == [(e.kind, e.message) for e in loops[1].events]
    assert loops[0].cycles == loops[1].cycles
    a, b = (loop.renderer.qp for loop in loops)
    assert (a.resets, a.polished) == (b.resets, b.polished)
    fused = loops[1].fused
    assert fused["run"] > 100 and fused["render"] > 50  # (until a glitch loses the pose: no IMU to re-establish it)
    assert b.resets > 0 if seed % 2 == 0 else b.polished > 0  # the solver that does not solve ran (and the other)
    kinds = {e.kind for e in loops[1].events}
    assert "environment" in kinds  # the flaky wall's NaN or exception was met


def test_the_output_law_uses_the_loops_limits_whatever_the_renderers(device):
    """A renderer whose limits were raised after the loop was built: it renders with its own, the loop's output
    law clips to the loop's (as on the Python path); never a command above them."""
    loops = _pair(device, _wall(device))
    for loop in loops:
        loop.renderer.limits = loop.renderer.limits * 2.5
    t, qa = _stream(device)
    for tk, qk in zip(t, qa, strict=True):
        a, b = (loop.step(qk, tk) for loop in loops)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
        assert np.all(np.abs(b) <= loops[1].limits)
    assert loops[1].fused["render"] > 1000 and np.abs(loops[1].command).max() == pytest.approx(loops[1].limits.max())
