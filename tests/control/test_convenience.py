"""The convenience calls' per-process cache, their closure check, and the compiled renderer against the Python one.

torques_for_wrench / solve_wrench keep one renderer per device and thread (nhh_pin.control.cache); these tests
check that it is reused, never shared between devices or threads, held weakly, never stale, and that what it
returns is what a fresh renderer (and the Python path) returns.
"""

import dataclasses
import gc
import math
import threading
import weakref

import numpy as np
import pytest
from helpers import regular_configurations

import nhh_pin
from nhh_pin.closed_chain import ChainState
from nhh_pin.control import WrenchRenderer, clear_caches
from nhh_pin.control.cache import cache_info, default_device
from nhh_pin.control.wrench import cached_renderer, solve_wrench, torques_for_wrench
from nhh_pin.errors import ClosureViolation, DeviceChangedError, InputError
from nhh_pin.model.closure_check import MISASSEMBLY, closure_tolerance


def _requests(rng, n):
    """Wrenches [N, N m] within the limits and saturating ones, interleaved."""
    small = rng.normal(0, [3, 3, 3, 0.03, 0.03, 0.03], (n, 6))
    large = rng.normal(0, [80, 80, 80, 1, 1, 1], (n, 6))
    out = np.empty((2 * n, 6))
    out[0::2], out[1::2] = small, large
    return out


@pytest.fixture
def fresh_cache():
    clear_caches()
    yield
    clear_caches()


def test_one_renderer_per_device_is_reused_and_the_default_device_is_built_once(device, fresh_cache):
    assert cache_info() == {"default_device": 0, "devices": 0}
    r = cached_renderer(device)
    assert cached_renderer(device) is r and r.qp is cached_renderer(device).qp  # the same OSQP workspace
    assert default_device() is default_device()
    assert cached_renderer() is cached_renderer(None) is not r
    assert cache_info() == {"default_device": 1, "devices": 2}
    clear_caches()
    assert cache_info() == {"default_device": 0, "devices": 0}
    assert cached_renderer(device) is not r  # rebuilt after clear_caches


def test_the_cached_calls_return_what_a_fresh_renderer_returns(device, rng, fresh_cache):
    """Exact and saturated requests, in the same order: the warm starts are the same, the torques too."""
    fresh = WrenchRenderer(device)
    qs = regular_configurations(device, rng, 40)
    for q, F in zip(qs * 2, _requests(rng, 40)):
        got = torques_for_wrench(q, F, device)
        np.testing.assert_array_equal(got, fresh.torques(q, F, check_closure=True))
    res = solve_wrench(qs[0], [60.0, -40.0, 20.0, 0.0, 0.0, 0.3], device)
    assert res.status == "qp"
    np.testing.assert_allclose(res.motor_torques, torques_for_wrench(qs[0], [60.0, -40.0, 20.0, 0.0, 0.0, 0.3], device),
                               atol=1e-9)


def test_devices_are_held_weakly_and_never_share_a_renderer(rng, fresh_cache):
    paper = nhh_pin.load()
    heavy = nhh_pin.load(nhh_pin.Design(handle_mass=0.5))
    q = paper.ik(0.3, math.radians(12.0), 0.2, 0.28)
    F = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    r_paper, r_heavy = cached_renderer(paper), cached_renderer(heavy)
    assert r_paper is not r_heavy and r_paper.qp is not r_heavy.qp and r_paper.compiled is not r_heavy.compiled
    assert r_paper.device.transmission is paper.transmission and r_heavy.device.model is heavy.model
    own = torques_for_wrench(q, F, heavy)
    np.testing.assert_array_equal(own, WrenchRenderer(heavy).torques(q, F))
    assert np.abs(own - torques_for_wrench(q, F, paper)).max() > 1e-4  # the heavier handle's gravity
    alive = weakref.ref(heavy)
    del heavy, r_heavy
    gc.collect()
    assert alive() is None  # the cache did not keep the device alive
    assert cache_info()["devices"] == 1


def test_a_device_whose_limits_changed_is_obeyed_at_the_next_call(device, fresh_cache):
    dev = nhh_pin.load()
    q = dev.ik(0.3, math.radians(12.0), 0.2, 0.28)
    F = np.array([60.0, -40.0, 20.0, 0.0, 0.0, 0.3])
    explicit = WrenchRenderer(dev)
    before = torques_for_wrench(q, F, dev)
    assert np.abs(before).max() > 0.5  # the nominal 0.8 N m budget in use
    with pytest.raises(ValueError, match="read-only"):
        dev.transmission.nominal[:] = 0.05  # the limits cannot change in place behind a renderer's back
    dev.transmission = dataclasses.replace(dev.transmission, nominal=np.full(4, 0.05))
    after = torques_for_wrench(q, F, dev)
    assert np.abs(after).max() <= 0.05
    np.testing.assert_array_equal(after, WrenchRenderer(dev).torques(q, F))
    assert np.abs(solve_wrench(q, F, dev).motor_torques).max() <= 0.05
    with pytest.raises(DeviceChangedError, match=r"transmission was replaced.*0\.8.*nominal \[0\.05"):
        explicit.torques(q, F)
    with pytest.raises(DeviceChangedError, match="transmission"):
        explicit.solve(q, F)
    current = WrenchRenderer(dev)
    dev.model = dev.model.copy()
    with pytest.raises(DeviceChangedError, match="Pinocchio model was replaced"):
        current.torques(q, F)
    assert cached_renderer(dev).device_changed() is None  # the cache rebuilt its own


def test_gravity_is_read_at_every_call_not_copied(fresh_cache):
    dev = nhh_pin.load()
    q = dev.ik(0.3, math.radians(12.0), 0.2, 0.28)
    upright = torques_for_wrench(q, np.zeros(6), dev)
    g0 = dev.gravity_torques(q)
    dev.model.gravity.linear = np.array([0.0, 0.0, -2 * 9.81])  # twice the gravity
    np.testing.assert_allclose(dev.gravity_torques(q), 2 * g0, rtol=1e-12)
    np.testing.assert_allclose(torques_for_wrench(q, np.zeros(6), dev), np.clip(2 * upright, -0.8, 0.8), rtol=1e-12)
    state = ChainState(dev.chain, q)
    np.testing.assert_allclose(dev.gravity_torques(q), state.actuated_gravity, rtol=1e-12)


def test_eight_threads_get_their_own_renderers_and_the_serial_results(device, rng, fresh_cache):
    qs = regular_configurations(device, rng, 25)
    calls = list(zip(qs * 20, _requests(rng, 250)))[:1000]
    serial_renderer = WrenchRenderer(device)
    serial = np.array([serial_renderer.torques(q, F, check_closure=True) for q, F in calls])
    results, renderers, errors = {}, {}, []

    def work(k):
        try:
            renderers[k] = cached_renderer(device)
            results[k] = np.array([torques_for_wrench(q, F, device) for q, F in calls])
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len({id(r) for r in renderers.values()}) == 8  # one renderer per thread
    for k in range(8):
        np.testing.assert_allclose(results[k], serial, rtol=0, atol=1e-9)
        assert np.abs(results[k]).max() <= 0.8


def test_a_bad_device_is_named():
    with pytest.raises(InputError, match="device: expected a nhh_pin.Device or None, got str"):
        torques_for_wrench(np.zeros(14), np.zeros(6), "paper")


# ---------------------------------------------------------------------------- the closure check's tolerance
def test_a_q_rounded_to_float32_is_accepted_as_float32_and_explained_as_float64(device, rng, fresh_cache):
    F = np.array([1.0, -0.5, 0.3, 0.0, 0.0, 0.01])
    worst = 0.0
    for q in regular_configurations(device, rng, 60):
        q32 = q.astype(np.float32)
        residual = device.closure_residual(q32.astype(float))
        tol = closure_tolerance(ChainState(device.chain, q32.astype(float)), np.dtype(np.float32))
        worst = max(worst, residual / tol)
        assert tol < MISASSEMBLY / 10  # a misassembly is never mistaken for rounding
        tau32 = torques_for_wrench(q32, F, device)
        np.testing.assert_allclose(tau32, torques_for_wrench(q, F, device), atol=1e-5)
        np.testing.assert_allclose(device.gravity_torques(q32), device.gravity_torques(q), atol=1e-5)
        if residual > 1e-9:
            with pytest.raises(ClosureViolation, match=r"float64 q .*pass it as a float32 array"):
                torques_for_wrench(q32.astype(float), F, device)
    assert 0.0 < worst < 1.0


def test_a_misassembled_q_is_refused_whatever_its_precision(device, fresh_cache):
    q = device.ik(0.3, math.radians(12.0), 0.2, 0.28)
    bad = q.copy()
    bad[device.joint_names.index("leg2_elbow")] += 2e-4  # a joint value off by 0.01 deg
    residual = device.closure_residual(bad)
    assert residual >= MISASSEMBLY
    for arr in (bad, bad.astype(np.float32)):
        for call in (lambda a: torques_for_wrench(a, np.zeros(6), device), device.gravity_torques, device.check_q,
                     lambda a: solve_wrench(a, np.zeros(6), device)):
            with pytest.raises(ClosureViolation, match="1e-05 and more is a misassembly") as err:
                call(arr)
            assert err.value.residual == pytest.approx(residual, rel=1e-3)
    small = q.copy()
    small[device.joint_names.index("leg2_elbow")] += 1e-7  # 1e-8 m: refused as float64, beyond float32 rounding too
    with pytest.raises(ClosureViolation, match="more than rounding a float64 q can explain"):
        device.gravity_torques(small)
    with pytest.raises(InputError, match="float16"):
        torques_for_wrench(q.astype(np.float16), np.zeros(6), device)


def test_the_compiled_residual_is_pinocchios_at_random_configurations(device, rng):
    """Assembled or not (random joint values within the limits): the same largest residual, weld included."""
    ct = device.compiled_terms()
    state = ChainState(device.chain)
    lo = np.where(np.isfinite(device.lower), device.lower, -np.pi)
    hi = np.where(np.isfinite(device.upper), device.upper, np.pi)
    for _ in range(300):
        q = rng.uniform(lo, hi)
        ref = state.update(q).residual_norm
        assert abs(ct.residual_norm(q) - ref) <= 1e-12 * max(1.0, ref)
        code, out = ct.evaluate(q)
        assert out[-1] == ct.residual_norm(q)
    q = device.ik(0.3, math.radians(12.0), 0.2, 0.28)
    assert ct.residual_norm(q) <= 1e-12 and abs(ct.residual_norm(q) - state.update(q).residual_norm) <= 1e-15


def test_the_compiled_se3_log_is_pinocchios():
    import pinocchio as pin

    from nhh_pin.model.compiled_terms import log6_into

    rng = np.random.default_rng(3)
    w, v = np.empty(3), np.empty(3)
    angles = [0.0, 1e-9, 1e-5, 1e-3, 0.5, 2.0, math.pi - 2e-2, math.pi - 5e-3, math.pi - 1e-7, math.pi]
    for angle in angles * 20:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        M = pin.SE3(pin.exp3(axis * angle), rng.normal(size=3) * 0.2)
        log6_into(M.rotation.copy(), M.translation.copy(), w, v)
        np.testing.assert_allclose(pin.exp6(pin.Motion(np.r_[v, w])).homogeneous, M.homogeneous, atol=1e-12)
        assert np.linalg.norm(w) <= math.pi + 1e-12
        if angle < math.pi - 1e-2:  # Pinocchio's own formula there: the same digits
            np.testing.assert_allclose(np.r_[v, w], pin.log6(M).vector, atol=1e-13)


# ---------------------------------------------------------------------------- compiled against Python
def test_the_compiled_renderer_is_the_python_one(device, rng):
    """Exact, saturated, gravity-clipped, huge and singular requests: the same torques and status."""
    fast, slow = WrenchRenderer(device), WrenchRenderer(device, compiled=False)
    assert fast.compiled is not None and slow.compiled is None
    qs = regular_configurations(device, rng, 30)
    qs.append(device.ik(math.radians(190.0), math.radians(26.0), math.radians(-25.0), 0.332))  # gravity beyond 0.8 N m
    requests = list(_requests(rng, 30)) + [np.array([1e200, 0, 0, 0, 0, 1e199]), np.array([0, 0, -1e120, 0, 0, 0])]
    seen = set()
    for q, F in zip(qs * 3, requests * 2):
        a, b = fast.solve(q, F, check_closure=True), slow.solve(q, F, check_closure=True)
        seen.add(a.status)
        assert a.status == b.status, (q, F)
        np.testing.assert_allclose(a.motor_torques, b.motor_torques, atol=1e-9)
        np.testing.assert_allclose(a.rendered_task, b.rendered_task, rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(a.motor_torques, fast.torques(q, F), atol=1e-9)  # a second solve, warm-started
        assert np.abs(a.motor_torques).max() <= 0.8
    assert {"exact", "qp", "gravity_clipped"} <= seen
    singular = _singular(device)
    for r in (fast, slow):
        assert r.terms(singular) is None and r.solve(singular, np.ones(6)).status == "singular"
        np.testing.assert_array_equal(r.torques(singular, np.ones(6)), np.zeros(4))


def _singular(device):
    """A configuration whose passive closure Jacobian is singular: every joint at zero (legs folded flat)."""
    q = np.zeros(device.model.nq)
    assert ChainState(device.chain, q).singularity_index < 1e-12
    return q
