"""Which laws a cycle runs (compiled or not, counted), why a cycle was not a normal one (counted), and the
messages of the faults on both paths."""

import math

import numpy as np
import pytest

from nhh_pin.control import HapticLoop, SafetySettings, WrenchRenderer
from nhh_pin.control.environments import Spring

DT = 1e-3
POSE = (0.3, math.radians(10), 0.0, 0.28)


class CrashingRenderer(WrenchRenderer):
    """Renders normally until armed, then its solver crashes."""

    armed = False

    def command(self, terms, F):
        if self.armed:
            raise RuntimeError("solver crashed")
        return super().command(terms, F)


def _loop(device, compiled, **kw):
    loop = HapticLoop(device, Spring(target_position=[0.1, 0.0, 0.3], stiffness=300.0), compiled=compiled, **kw)
    q = device.ik(*POSE)
    loop.start(q)
    return loop, device.actuated(q)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_normal_cycles_run_the_compiled_laws_only_when_compiled(device, compiled):
    loop, qa = _loop(device, compiled)
    for k in range(50):  # every joint moving: no frozen-encoder rule applies
        loop.step(qa + np.array([1e-4, -1e-4, 1e-4, 1e-5]) * k, k * DT)
    assert loop.status == "exact"
    assert loop.laws.compiled is compiled and loop.renderer.laws.compiled is compiled
    assert loop.cycles == {"normal": 50}
    assert loop.compiled_cycles == (50 if compiled else 0)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_why_a_cycle_was_not_normal_is_counted(device, compiled):
    loop, qa = _loop(device, compiled)
    move = np.array([1e-4, -1e-4, 1e-4, 1e-5])
    for k in range(20):
        loop.step(qa + move * k, k * DT)
    loop.step(np.full(4, np.nan), 20 * DT)  # a NaN reading
    loop.step(qa + move * 21, 20 * DT)  # the same time stamp again: a clock fault
    for k in range(22, 40):  # then the fault clears over recovery_cycles good cycles
        loop.step(qa + move * k, k * DT)
    loop.reset()
    loop.step(qa, 41 * DT)  # unhomed
    counts = dict(loop.cycles)
    assert counts.pop("non_finite_encoder") == 1 and counts.pop("clock") == 1 and counts.pop("unhomed") == 1
    assert counts.pop("recovering") == loop.safety.recovery_cycles - 1
    assert counts == {"normal": 20 + 18 - (loop.safety.recovery_cycles - 1)}
    assert loop.compiled_cycles == (counts["normal"] if compiled else 0)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_fault_messages_name_what_arrived(device, compiled):
    loop, qa = _loop(device, compiled)
    for k in range(5):
        loop.step(qa, k * DT)
    loop.step("four numbers", 5 * DT)
    assert loop.fault.kind == "non_finite_encoder"
    assert loop.fault.message.startswith("unreadable sample (ValueError: ")
    assert loop.fault.t == 4 * DT  # stamped at the last good time: the sample had none
    loop.step(qa, math.nan)
    assert loop.fault.kind == "clock" and loop.fault.message == "non-finite time stamp nan"
    assert loop.fault.t == 4 * DT


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_a_crashing_solver_is_a_named_fault(device, compiled):
    renderer = CrashingRenderer(device)
    loop, qa = _loop(device, compiled, renderer=renderer, safety=SafetySettings(max_force=500.0))
    for k in range(5):  # normal cycles first
        loop.step(qa, k * DT)
    assert loop.fault is None and loop.compiled_cycles == (5 if compiled else 0)
    renderer.armed = True
    loop.step(qa, 5 * DT)
    assert loop.fault is not None and loop.fault.kind == "solver"
    assert loop.fault.message == "RuntimeError: solver crashed"
    assert np.all(np.abs(loop.command) <= loop.limits)
