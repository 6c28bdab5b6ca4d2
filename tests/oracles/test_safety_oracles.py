"""The haptic loop's safety layer against its formulas, through the public behaviour only.

``HapticLoop.step`` is driven with synthetic encoder streams; the checks read the returned motor
torques, ``loop.wanted`` (the wrench after the safety layer) and ``loop.state`` (the handle state the
environment saw). Formulas (``nhh_pin.control.safety`` docstring and ``SafetySettings``):

* velocity: first-order low-pass of the encoder differences, ``x += (1 - exp(-2 pi f_c dt)) (d/dt - x)``,
  so a velocity step ``u`` at ``t0`` is estimated as ``u (1 - exp(-2 pi f_c (t - t0)))`` whatever the dt's;
* overspeed: beyond ``speed_limit`` the force gets ``- overspeed_damping (1 - speed_limit / speed) v``;
* ramp: the environment's wrench times ``(t - t_start) / ramp_time`` until 1, restarting after a fault;
* caps: force and torque norms at ``max_force`` / ``max_torque``, direction kept, applied to the total;
* the final clip of the motor torques to the limits, whatever the torque solver returns.
"""

import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import MODULE_SCOPE

import nhh_pin
from nhh_pin import HapticLoop, SafetySettings

DT = 1e-3


class Zero:
    def wrench(self, state):
        return np.zeros(6)


class Constant:
    def __init__(self, F):
        self.F = np.asarray(F, dtype=float)
        self.seen = []

    def wrench(self, state):
        self.seen.append(state)
        return self.F.copy()


class Garbage:
    def __init__(self, value):
        self.value = value

    def wrench(self, state):
        return self.value


class MisbehavingRenderer:
    """The loop's renderer, except that the torque solver returns ``value`` (finite garbage, NaN, wrong shape).

    Swapped in for ``loop.renderer`` after construction; everything else is delegated. The torque call is
    ``torques_from_terms(terms, F) -> (tau, status, detail)`` before the re-layout and
    ``command(terms, F) -> (tau, status)`` after it: both are answered.
    """

    def __init__(self, renderer, value):
        self._inner = renderer
        self.value = value

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def torques_from_terms(self, terms, F):
        return np.asarray(self.value, dtype=float), "exact", None

    def command(self, terms, F):
        return np.asarray(self.value, dtype=float), "exact"


@pytest.fixture(scope=MODULE_SCOPE)
def start(device):
    q = device.ik(0.3, math.radians(10), 0.0, 0.28)
    return q, device.actuated(q)


@pytest.fixture(params=[True, False], ids=["compiled", "python"])
def compiled(request):
    """Both paths of the loop: the normal cycles through the compiled kernel, or the Python path."""
    return request.param


def _loop(device, env, q0, compiled=True, **safety):
    """A loop started at ``q0``; the per-cycle slew limit is lifted unless given (its own test is elsewhere).

    ``compiled``: the normal cycles through the compiled kernel (the default) or the Python path; the
    backstops exist on both.
    """
    safety.setdefault("max_torque_step", 100.0)
    loop = HapticLoop(device, env, SafetySettings(**safety), compiled=compiled)
    loop.start(q0)
    return loop


def _hold(loop, qa, t0=0.0, n=3):
    tau = None
    for k in range(n):
        tau = loop.step(qa, t0 + k * DT)
    return tau


# ------------------------------------------------------------------ velocity filter
@pytest.mark.parametrize("cutoff", [20.0, 100.0])
def test_velocity_estimate_follows_the_first_order_step_response(device, start, rng, cutoff, compiled):
    q0, qa0 = start
    loop = _loop(device, Zero(), q0, compiled=compiled, velocity_cutoff=cutoff)
    u = np.array([0.03, -0.02, 0.025, 0.02])  # [rad/s, rad/s, rad/s, m/s]: a velocity step at t0
    t0 = 0.1
    t = t0 + np.r_[0.0, np.cumsum(rng.uniform(0.4, 1.6, 80) * DT)]  # jittered stamps, below the stale timeout
    twist = np.zeros(6)  # the documented law, re-implemented: first-order filter of pose differences
    prev = None
    for tk in t:
        loop.step(qa0 + u * (tk - t0), tk)
        assert loop.status == "exact", loop.fault
        expected = u * (1.0 - math.exp(-2 * math.pi * cutoff * (tk - t0)))
        st = loop.state
        np.testing.assert_allclose(st.qa_dot, expected, rtol=1e-7, atol=1e-12)
        M = device.pose(st.q).placement
        if prev is not None:
            dt = tk - prev[0]
            rate = np.concatenate([(M.translation - prev[1]) / dt, pin.log3(M.rotation @ prev[2].T) / dt])
            twist += (1.0 - math.exp(-2 * math.pi * cutoff * dt)) * (rate - twist)
        prev = (tk, M.translation.copy(), M.rotation.copy())
        np.testing.assert_allclose(st.linear_velocity, twist[:3], rtol=1e-6, atol=1e-10)
        np.testing.assert_allclose(st.angular_velocity, twist[3:], rtol=1e-6, atol=1e-10)
        np.testing.assert_allclose(st.position, M.translation, atol=1e-14)
    # physics: once settled, the twist is the handle Jacobian times the joint-rate step (first order in dt)
    J = device.handle_jacobian(loop.state.q)
    np.testing.assert_allclose(loop.state.linear_velocity, J[:3] @ loop.state.qa_dot, rtol=0.05, atol=2e-4)
    np.testing.assert_allclose(loop.state.angular_velocity, J[3:] @ loop.state.qa_dot, rtol=0.05, atol=2e-3)
    # and the step down: from the last estimate x_end, stopping at t1 decays as exp(-2 pi f_c (t - t1))
    x_end, t1, qa1 = loop.state.qa_dot.copy(), t[-1], qa0 + u * (t[-1] - t0)
    for k in range(1, 30):
        tk = t1 + k * DT
        loop.step(qa1, tk)
        np.testing.assert_allclose(loop.state.qa_dot, x_end * math.exp(-2 * math.pi * cutoff * (tk - t1)),
                                   rtol=1e-7, atol=1e-12)


# ------------------------------------------------------------------ overspeed damping, ramp, caps
def test_overspeed_damping_law(device, start, compiled):
    q0, qa0 = start
    s = SafetySettings(speed_limit=0.05, max_speed=2.0, overspeed_damping=7.0, max_force=100.0, velocity_cutoff=20.0,
                       max_torque_step=100.0)
    loop = HapticLoop(device, Zero(), s, compiled=compiled)
    loop.start(q0)
    u = np.array([0.2, -0.3, 0.25, 0.12])  # the filtered handle speed rises through the limit
    below = above = 0
    for k in range(60):
        loop.step(qa0 + u * k * DT, k * DT)
        v = loop.state.linear_velocity
        speed = float(np.linalg.norm(v))
        if speed > s.speed_limit:
            above += 1
            expected = -s.overspeed_damping * (1.0 - s.speed_limit / speed) * v
        else:
            below += 1
            expected = np.zeros(3)
        np.testing.assert_allclose(loop.wanted[:3], expected, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(loop.wanted[3:], 0.0)
        assert loop.wanted[:3] @ v <= 0.0  # damping: never pushes along the motion
    assert below > 3 and above > 10


def test_caps_apply_to_the_total_after_the_damping(device, start, compiled):
    q0, qa0 = start
    s = SafetySettings(speed_limit=0.05, max_speed=2.0, overspeed_damping=40.0, max_force=0.5, ramp_time=1e-3,
                       velocity_cutoff=200.0, max_torque_step=100.0)
    F = np.array([0.2, -0.1, 0.3, 0.0, 0.0, 0.0])
    loop = HapticLoop(device, Constant(F), s, compiled=compiled)
    loop.start(q0)
    u = np.array([0.3, -0.3, 0.3, 0.15])
    capped = 0
    for k in range(30):
        t = k * DT
        loop.step(qa0 + u * t, t)
        v = loop.state.linear_velocity
        speed = float(np.linalg.norm(v))
        ramp = min(1.0, t / s.ramp_time)
        f = ramp * F[:3] - (s.overspeed_damping * (1 - s.speed_limit / speed) * v if speed > s.speed_limit else 0.0)
        n = np.linalg.norm(f)
        expected = f * min(1.0, s.max_force / n) if n > 0 else f
        capped += n > s.max_force
        np.testing.assert_allclose(loop.wanted[:3], expected, rtol=1e-12, atol=1e-15)
    assert capped > 5


@pytest.mark.parametrize("F, max_force, max_torque", [
    ([30.0, 40.0, 0.0, 0.3, 0.0, 0.4], 10.0, 0.2),  # both over: scaled to the caps, direction kept
    ([3.0, -4.0, 1.0, 0.05, 0.02, -0.01], 10.0, 0.2),  # both under: unchanged
    ([1e200, -1e200, 1e200, 1e150, 0.0, 0.0], 10.0, 0.2),  # absurd but finite requests
])
def test_force_and_torque_caps(device, start, F, max_force, max_torque, compiled):
    q0, qa0 = start
    F = np.array(F)
    loop = _loop(device, Constant(F), q0, compiled=compiled, ramp_time=DT, max_force=max_force, max_torque=max_torque)
    tau = _hold(loop, qa0, n=3)  # t = 2 ms: past the ramp
    f, m = F[:3], F[3:]
    nf, nm = math.hypot(*f), math.hypot(*m)
    np.testing.assert_allclose(loop.wanted[:3], f * min(1.0, max_force / nf), rtol=1e-12)
    np.testing.assert_allclose(loop.wanted[3:], m * min(1.0, max_torque / nm), rtol=1e-12)
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= loop.limits)


def test_ramp_from_the_first_cycle_and_after_a_fault(device, start, compiled):
    q0, qa0 = start
    F = np.array([1.0, -2.0, 0.5, 0.01, 0.02, -0.03])
    ramp_time = 0.02
    loop = _loop(device, Constant(F), q0, compiled=compiled, ramp_time=ramp_time, recovery_cycles=1)
    t_start = 0.25  # not 0: the ramp runs from the first cycle's stamp
    # a hand's tremor along the shaft (one count), else the still readings under a push are a frozen encoder
    tremor = [np.r_[0.0, 0.0, 0.0, 1e-6 * (k % 2)] for k in range(30)]
    for k in range(30):
        t = t_start + k * DT
        loop.step(qa0 + tremor[k], t)
        np.testing.assert_allclose(loop.wanted, F * min(1.0, (t - t_start) / ramp_time), rtol=1e-9, atol=1e-15)
    t_fault = t_start + 30 * DT
    loop.step(np.r_[qa0[:3], np.nan], t_fault)
    assert loop.status == "fault" and np.all(loop.wanted == 0.0)
    t_back = t_fault + DT  # one good cycle clears the fault (recovery_cycles=1): the ramp restarts there
    for k in range(25):
        t = t_back + k * DT
        loop.step(qa0 + tremor[k], t)
        np.testing.assert_allclose(loop.wanted, F * min(1.0, (t - t_back) / ramp_time), rtol=1e-9, atol=1e-15)


# ------------------------------------------------------------------ final clip, garbage from components
def test_torques_from_a_misbehaving_solver_are_clipped_to_the_limits(device, start, compiled):
    q0, qa0 = start
    loop = _loop(device, Zero(), q0, compiled=compiled)
    _hold(loop, qa0)
    lim = loop.limits
    garbage = np.array([1e3, -1e3, 0.5 * lim[2], -1e9])
    loop.renderer = MisbehavingRenderer(loop.renderer, garbage)
    tau = loop.step(qa0, 3 * DT)
    np.testing.assert_array_equal(tau, np.clip(garbage, -lim, lim))
    assert loop.fault is None
    # non-finite solver output: a solver fault, gravity compensation only (clipped)
    loop.renderer.value = np.array([np.nan, 0.0, 0.0, 0.0])
    tau = loop.step(qa0, 4 * DT)
    assert loop.fault is not None and loop.fault.kind == "solver"
    np.testing.assert_allclose(tau, np.clip(device.gravity_motor_torques(loop.q), -lim, lim), atol=1e-15)


def test_a_solver_returning_the_wrong_shape_is_a_fault(device, start, compiled):
    q0, qa0 = start
    loop = _loop(device, Zero(), q0, compiled=compiled)
    _hold(loop, qa0)
    loop.renderer = MisbehavingRenderer(loop.renderer, np.zeros(3))
    tau = loop.step(qa0, 3 * DT)
    assert loop.fault is not None and loop.fault.kind == "solver" and tau.shape == (4,)


GARBAGE = {"5-vector": [1.0, 2.0, 3.0, 4.0, 5.0], "str": "not a wrench", "None": None, "inf": [np.inf, 0, 0, 0, 0, 0],
           "ragged": [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0, 7.0]]}


@pytest.mark.parametrize("value", list(GARBAGE.values()), ids=list(GARBAGE))
def test_garbage_from_the_environment_is_a_fault_with_safe_torques(device, start, value, compiled):
    q0, qa0 = start
    loop = _loop(device, Garbage(value), q0, compiled=compiled)
    tau = _hold(loop, qa0, n=1)
    assert loop.fault is not None and loop.fault.kind == "environment"
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= loop.limits)
    np.testing.assert_allclose(tau, device.gravity_motor_torques(loop.q), atol=1e-15)
    np.testing.assert_array_equal(loop.wanted, 0.0)


def test_gravity_fallback_is_clipped_when_gravity_exceeds_a_motor(start):
    """A handle so heavy that holding it needs more than the translation motor's rating."""
    dev = nhh_pin.load(nhh_pin.Design(handle_mass=30.0))
    q = dev.ik(0.3, math.radians(10), 0.0, 0.28)
    qa = dev.actuated(q)
    loop = HapticLoop(dev, Zero(), SafetySettings(max_torque_step=100.0))
    loop.start(q)
    raw = dev.gravity_motor_torques(q)
    lim = loop.limits
    assert np.any(np.abs(raw) > lim)  # the scenario is what it claims
    tau = loop.step(qa, 0.0)
    np.testing.assert_allclose(tau, np.clip(raw, -lim, lim), atol=1e-15)
    tau = loop.step(np.r_[qa[:3], np.nan], DT)  # a fault: the fallback is clipped too
    assert loop.status == "fault"
    np.testing.assert_allclose(tau, np.clip(raw, -lim, lim), atol=1e-15)
