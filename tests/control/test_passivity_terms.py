"""The passivity condition of a sampled wall whose damping acts through the loop's velocity filter.

The frequency-domain terms (:func:`nhh_pin.control.stiffness.passivity_terms`) against the work a sampled, held,
delayed wall takes from motions computed sample by sample in the time domain: the filter is run as its recurrence
here, not as the transfer function the terms use.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import nhh_pin
from nhh_pin.analysis.zwidth.theory import sampled_passivity_limit
from nhh_pin.control import SafetySettings, StiffnessCap
from nhh_pin.control.stiffness import VELOCITY_CUTOFF, largest_passive_stiffness, passivity_terms
from nhh_pin.errors import InputError
from nhh_pin.hardware import TwinErrors

CASES = [  # cycles per period N, delay d, cutoff [Hz] (None: backward difference), K [N/m], B [N s/m], T [s]
    (10, 1, 100.0, 400.0, 0.13, 1e-3),
    (37, 0, None, 300.0, 0.3, 1e-3),
    (7, 2, 50.0, 100.0, 0.5, 5e-4),
    (200, 1, 100.0, 1000.0, 0.0, 1e-3),
    (13, 1, 100.0, 700.0, 0.2, 2.5e-4),
]


def _wall_work(N: int, d: int, cutoff: float | None, K: float, B: float, T: float, linear: bool) -> tuple[float, float]:
    """``(wall, viscous per unit b)``: the work [J] a motion through the samples ``x_k = A sin(2 pi k / N)`` does on
    the wall ``F_k = K x_{k-d} + B v_{k-d}`` held over each cycle, per period in steady state, and the viscous
    dissipation [J per N s/m] of the same motion: linear between the samples (``linear``) or the sinusoid itself."""
    A, periods = 1e-3, 400
    k = np.arange(N * periods + 1)
    x = A * np.sin(2.0 * math.pi * k / N)
    y = np.r_[0.0, np.diff(x) / T]                   # backward difference
    v = y.copy()
    if cutoff is not None:
        a = 1.0 - math.exp(-2.0 * math.pi * cutoff * T)
        v[0] = 0.0
        for i in range(1, v.size):                   # y += a (x - y), sample by sample
            v[i] = v[i - 1] + a * (y[i] - v[i - 1])
    F = K * x + B * v
    F = np.r_[np.zeros(d), F[:F.size - d]]
    tail = N * 100                                   # the last 100 periods: the filter's transient is gone
    wall = float(np.sum(F[:-1][-tail:] * np.diff(x)[-tail:])) / 100
    omega = 2.0 * math.pi / (N * T)
    viscous = float(np.sum(np.diff(x) ** 2) / T) / periods if linear else math.pi * omega * A ** 2
    return wall, viscous


@pytest.mark.parametrize("case", CASES)
def test_the_terms_are_the_work_of_the_sampled_wall(case):
    """Over a motion linear between the samples (the least dissipating one, Colgate & Schenkel's), the wall takes
    ``-(K alpha + B beta)`` times the viscous dissipation per unit b; over the sinusoid, ``c = 2 (1 - cos theta) /
    theta^2`` times that (the docstring's factor)."""
    N, d, cutoff, K, B, T = case
    theta = 2.0 * math.pi / N
    alpha, beta = passivity_terms(np.array([theta]), T, d, cutoff)
    g = K * float(alpha[0]) + B * float(beta[0])
    wall, viscous = _wall_work(N, d, cutoff, K, B, T, linear=True)
    assert wall == pytest.approx(-g * viscous, rel=1e-6, abs=1e-15)
    wall_s, viscous_s = _wall_work(N, d, cutoff, K, B, T, linear=False)
    c = 2.0 * (1.0 - math.cos(theta)) / theta ** 2
    assert wall_s == pytest.approx(-g * c * viscous_s, rel=1e-6, abs=1e-15)


def test_the_filter_lowers_the_limit_of_a_damped_wall():
    """At B = 0 the filter changes nothing (2 b / (T (2 d + 1))); with damping the filtered velocity lags and the
    backward difference's limit is too high: measured, b/4 at 1, 2 and 4 kHz, one cycle of delay, 100 Hz."""
    b = 0.51
    for rate in (1000.0, 2000.0, 4000.0):
        T = 1.0 / rate
        bd = sampled_passivity_limit(b, T, 0.0, 1)
        assert sampled_passivity_limit(b, T, 0.0, 1, velocity_cutoff=100.0) == pytest.approx(bd, rel=1e-9)
        assert bd == pytest.approx(2 * b / (3 * T), rel=1e-6)
        damped_bd = sampled_passivity_limit(b, T, b / 4, 1)
        damped = sampled_passivity_limit(b, T, b / 4, 1, velocity_cutoff=100.0)
        assert damped < damped_bd / 1.1          # 12 %, 17 %, 20 % too high
        assert damped > bd                       # some damping still helps
    # where the damping alone exceeds b at high frequencies the filter, attenuating them, lets a stiffness through
    assert sampled_passivity_limit(b, 1e-3, 2 * b, 1) == 0.0
    assert sampled_passivity_limit(b, 1e-3, 2 * b, 1, velocity_cutoff=100.0) > 0.0


def test_largest_passive_stiffness_is_the_condition_at_every_frequency():
    theta = np.linspace(math.pi / 4001, math.pi, 4001)
    alpha, beta = passivity_terms(theta, 1e-3, 1, 100.0)
    for B in (0.0, 0.1, 0.5):
        K = largest_passive_stiffness(0.51, B, alpha, beta)
        assert np.max(K * alpha + B * beta) == pytest.approx(0.51, rel=1e-12)
        assert np.max(1.001 * K * alpha + B * beta) > 0.51
    assert largest_passive_stiffness(0.51, 10.0, alpha, beta) == 0.0
    assert largest_passive_stiffness(0.51, 0.0, -np.abs(alpha), beta) == math.inf   # no frequency binds


def test_the_cap_is_made_for_the_loops_filter():
    """The cap's damped limit is the filtered condition's; a loop whose filter differs from the cap's refuses it."""
    dev = nhh_pin.load()
    draw = TwinErrors().draw(dev, seed=0)
    cap = StiffnessCap(dev, draw, 1000.0)
    assert cap.velocity_cutoff == VELOCITY_CUTOFF == SafetySettings().velocity_cutoff
    assert "100 Hz" in repr(cap)
    assert cap.stiffness_limit(0.51, 0.13) == pytest.approx(
        sampled_passivity_limit(0.51, 1e-3, 0.13, 1, 4001, velocity_cutoff=100.0), rel=2e-3)
    assert cap.stiffness_limit(0.51) == pytest.approx(2 * 0.51 / 3e-3, rel=1e-12)
    bd = StiffnessCap(dev, draw, 1000.0, velocity_cutoff=None)
    assert bd.stiffness_limit(0.51, 0.13) > 1.1 * cap.stiffness_limit(0.51, 0.13)
    assert "backward difference" in repr(bd)
    SafetySettings(stiffness_cap=cap)
    for other, settings in ((bd, {}), (cap, {"velocity_cutoff": 200.0}),
                            (StiffnessCap(dev, draw, 1000.0, velocity_cutoff=50.0), {})):
        with pytest.raises(InputError, match="velocity filter"):
            SafetySettings(stiffness_cap=other, **settings)
    SafetySettings(stiffness_cap=StiffnessCap(dev, draw, 1000.0, velocity_cutoff=200.0), velocity_cutoff=200.0)
    for name in ("velocity_cutoff", "rate_hz", "delay"):   # what its frequencies were computed with: read-only
        with pytest.raises(AttributeError):
            setattr(bd, name, 100.0)
    for bad in (0.0, -1.0, math.nan, math.inf, "100"):
        with pytest.raises(InputError, match="velocity_cutoff"):
            StiffnessCap(dev, draw, 1000.0, velocity_cutoff=bad)


def test_bad_terms_are_typed_errors():
    for kwargs, match in (({"theta": np.array([0.0])}, "theta"), ({"theta": np.array([4.0])}, "theta"),
                          ({"theta": np.array([math.nan])}, "theta"), ({"theta": np.array([])}, "theta"),
                          ({"period": 0.0}, "period"), ({"delay": 1.5}, "delay"), ({"delay": -1}, "delay"),
                          ({"velocity_cutoff": -100.0}, "velocity_cutoff")):
        with pytest.raises(InputError, match=match):
            passivity_terms(**{"theta": np.array([0.5]), "period": 1e-3, **kwargs})
    with pytest.raises(InputError, match="finite"):
        largest_passive_stiffness(math.nan, 0.0, np.ones(3), np.ones(3))
    with pytest.raises(InputError, match="size"):
        largest_passive_stiffness(0.5, 0.0, np.ones(3), np.ones(2))


def test_a_loop_given_a_cap_for_another_filter_after_it_was_built_withholds_the_wall():
    """Settings replaced on a running loop are checked again at the cap's first use: a cap made for a 50 Hz filter on
    a loop whose filter is 100 Hz is an "environment" fault (the wrench withheld), never a wall rendered with it."""
    from nhh_pin import HapticLoop
    from nhh_pin.control import VirtualWall

    dev = nhh_pin.load()
    draw = TwinErrors().draw(dev, seed=0)
    q = dev.q_home
    P = dev.pose(q).placement
    n = P.rotation[:, 0]
    wall = VirtualWall(point=P.translation + 0.001 * n, normal=n, stiffness=100.0, damping=0.0)
    for compiled in (True, False):
        loop = HapticLoop(dev, wall, SafetySettings(stiffness_cap=StiffnessCap(dev, draw, 1000.0)), compiled=compiled)
        loop.start(q)
        counts = dev.actuated(q)
        for k in range(3):
            loop.step(counts, t=1e-3 * (k + 1))
        assert not any(e.kind == "environment" for e in loop.watchdog.events)
        loop.safety = (SafetySettings(stiffness_cap=StiffnessCap(dev, draw, 1000.0,
                                                                                     velocity_cutoff=50.0),
                                                          velocity_cutoff=50.0))
        for k in range(3, 6):
            loop.step(counts, t=1e-3 * (k + 1))
        faults = [e for e in loop.watchdog.events if e.kind == "environment"]
        assert faults and "velocity filter at 100 Hz" in faults[0].message
