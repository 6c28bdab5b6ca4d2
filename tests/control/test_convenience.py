"""The convenience calls' per-process cache, their closure check, and the compiled renderer against the Python one.

torques_for_wrench / solve_wrench keep one renderer per device and thread (nhh_pin.control.cache); these tests
check that it is reused, never shared between devices or threads, held weakly, never stale, and that what it
returns is what a fresh renderer (and the Python path) returns.
"""

import dataclasses
import gc
import math
import threading
import warnings
import weakref

import numpy as np
import pytest
from helpers import regular_configurations

import nhh_pin
from nhh_pin.closed_chain import ChainState
from nhh_pin.control import WrenchRenderer, clear_caches
from nhh_pin.control.cache import cache_info, default_device
from nhh_pin.control.wrench import solve_wrench, torques_for_wrench
from nhh_pin.errors import ClosureViolation, DeviceChangedError, InputError, SingularConfigurationError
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
    q = device.ik(0.3, math.radians(12.0), 0.2, 0.28)
    F = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert cache_info() == {"default_device": 0, "devices": 0, "built": 0}
    for _ in range(5):
        torques_for_wrench(q, F, device)
        solve_wrench(q, F, device)
    assert cache_info() == {"default_device": 0, "devices": 1, "built": 1}  # one renderer for every call
    assert default_device() is default_device()
    torques_for_wrench(q, F)
    torques_for_wrench(q, F)
    assert cache_info() == {"default_device": 1, "devices": 2, "built": 2}
    clear_caches()
    assert cache_info() == {"default_device": 0, "devices": 0, "built": 0}
    torques_for_wrench(q, F, device)
    assert cache_info()["built"] == 1  # rebuilt after clear_caches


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
    F = np.array([60.0, -40.0, 20.0, 0.0, 0.0, 0.3])  # saturating: each renderer's OSQP warm start is its own
    for _ in range(3):  # (the warm-started repeats agree with a fresh renderer to OSQP's tolerance)
        own = torques_for_wrench(q, F, heavy)
        np.testing.assert_allclose(torques_for_wrench(q, F, paper), WrenchRenderer(paper).torques(q, F), atol=1e-9)
    np.testing.assert_allclose(own, WrenchRenderer(heavy).torques(q, F), atol=1e-9)
    assert np.abs(own - torques_for_wrench(q, F, paper)).max() > 1e-4  # the heavier handle's gravity
    assert cache_info()["built"] == 2
    alive = weakref.ref(heavy)
    del heavy
    gc.collect()
    assert alive() is None  # the cache did not keep the device alive
    assert cache_info()["devices"] == 1
    with pytest.raises(InputError, match="device: expected a nhh_pin.Device or None, got ProxyType"):
        torques_for_wrench(q, F, weakref.proxy(paper))


def test_a_device_whose_limits_changed_is_obeyed_at_the_next_call(fresh_cache):
    dev = nhh_pin.load()
    q = dev.ik(0.3, math.radians(12.0), 0.2, 0.28)
    F = np.array([60.0, -40.0, 20.0, 0.0, 0.0, 0.3])
    explicit = WrenchRenderer(dev)
    before = torques_for_wrench(q, F, dev)
    assert np.abs(before).max() > 0.5  # the nominal 0.8 N m budget in use
    nominal = dev.transmission.nominal
    with pytest.raises(ValueError, match="read-only"):
        nominal[:] = 0.05  # the limits cannot change in place behind a renderer's back
    with pytest.raises(ValueError, match="cannot set WRITEABLE"):
        nominal.flags.writeable = True  # nor be made writable again
    dev.transmission = dataclasses.replace(dev.transmission, nominal=np.full(4, 0.05))
    after = torques_for_wrench(q, F, dev)
    assert np.abs(after).max() <= 0.05
    np.testing.assert_array_equal(after, WrenchRenderer(dev).torques(q, F))
    assert np.abs(solve_wrench(q, F, dev).motor_torques).max() <= 0.05
    assert cache_info()["built"] == 2  # rebuilt once for the new limits
    terms = explicit.compiled.terms(q)
    for call in (lambda: explicit.torques(q, F), lambda: explicit.solve(q, F), lambda: explicit.terms(q),
                 lambda: explicit.command(terms, F)):
        with pytest.raises(DeviceChangedError, match=r"transmission was replaced.*0\.8.*nominal \[0\.05.*; build a "
                                                     r"new WrenchRenderer for it \(torques_for_wrench and solve_wrench"):
            call()
    with pytest.raises(InputError, match="ratios .* are built into the model"):
        dev.transmission = dataclasses.replace(dev.transmission, ratios=np.full(4, 3.0))
    with pytest.raises(AttributeError):
        dev.model = dev.model.copy()  # the model is the device's own: not replaceable
    with pytest.raises(InputError, match="Transmission.nominal: expected 4 positive values"):
        dataclasses.replace(dev.transmission, nominal=np.array([-0.1, 0.8, 0.8, 0.8]))


def test_a_loop_whose_device_changed_faults_towards_zero(fresh_cache):
    dev = nhh_pin.load()
    q = dev.ik(0.3, math.radians(12.0), 0.2, 0.28)
    for compiled in (True, False):
        loop = nhh_pin.HapticLoop(dev, nhh_pin.Spring(target_position=[0.1, 0.0, 0.3], stiffness=300.0),
                                  compiled=compiled)
        loop.start(q)
        qa = dev.actuated(q)
        moving = np.array([1e-5, -1e-5, 1e-5, 1e-6])  # every joint moving: no frozen-encoder rule applies
        for k in range(600):
            loop.step(qa + moving * k, k * 1e-3)
        assert loop.status in ("exact", "qp")
        old = dev.transmission
        dev.transmission = dataclasses.replace(old, nominal=np.full(4, 0.01))
        for k in range(600, 700):
            tau = loop.step(qa + moving * k, k * 1e-3)
        assert loop.status == "fault" and loop.fault.kind == "solver"
        assert "the device changed since this loop was built" in loop.fault.message
        np.testing.assert_array_equal(tau, np.zeros(4))  # slewed to zero, not to the old limits' gravity
        dev.transmission = old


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
    results, errors = {}, []

    def work(k):
        try:
            results[k] = np.array([torques_for_wrench(q, F, device) for q, F in calls])
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert cache_info()["built"] == 8  # one renderer per thread
    for k in range(8):
        np.testing.assert_allclose(results[k], serial, rtol=0, atol=1e-9)
        assert np.abs(results[k]).max() <= 0.8


def test_strided_and_read_only_inputs_take_the_compiled_path_as_they_are(device, fresh_cache):
    q = device.ik(0.3, math.radians(12.0), 0.2, 0.28)
    F = np.array([60.0, -40.0, 20.0, 0.0, 0.0, 0.3])
    ref = WrenchRenderer(device).torques(q, F, check_closure=True)
    strided = np.repeat(q, 2)[::2]
    frozen_F = F.copy()
    frozen_F.flags.writeable = False
    frozen_q = q.copy()
    frozen_q.flags.writeable = False
    for qq, FF in ((strided, F), (q, frozen_F), (frozen_q, F), (strided, np.repeat(F, 3)[::3])):
        np.testing.assert_array_equal(WrenchRenderer(device).torques(qq, FF, check_closure=True), ref)
        np.testing.assert_array_equal(device.gravity_torques(qq), device.gravity_torques(q))


def test_a_non_finite_gravity_is_a_named_error_not_nan_torques(fresh_cache):
    import pinocchio as pin

    dev = nhh_pin.load()
    q = dev.ik(0.3, math.radians(12.0), 0.2, 0.28)
    for g in (np.nan, np.inf):
        dev.model.gravity = pin.Motion(np.array([0.0, 0.0, g]), np.zeros(3))
        for call in (lambda: torques_for_wrench(q, np.full(6, 1e200), dev), lambda: dev.gravity_torques(q),
                     lambda: WrenchRenderer(dev).solve(q, np.zeros(6))):
            with pytest.raises(InputError, match="gravity vector is not finite"):
                call()


def test_closure_verdicts_are_right_from_many_threads_at_once(device, rng):
    """The closure check keeps no shared work space (it builds its own state when it must bound the
    rounding): four threads checking rounded and misassembled float32 inputs at once get the right
    verdict every time, while another thread moves the device's own work space."""
    good = [q.astype(np.float32) for q in regular_configurations(device, rng, 10)]
    bad = []
    for q in regular_configurations(device, rng, 10):
        q = q.copy()
        q[device.joint_names.index("leg2_elbow")] += 2e-5  # residual ~1e-6: beyond float32 rounding
        bad.append(q.astype(np.float32))
    wound = device.home().copy()
    for leg in (1, 2, 3):
        wound[device.joint_names.index(f"leg{leg}_theta")] += 2000 * np.pi  # the same pose, far-off joint values
    wrong, stop = [], threading.Event()

    def churn():
        while not stop.is_set():
            device.pose(wound, check_closure=False)

    def check():
        r = WrenchRenderer(device)
        for _ in range(2):
            for q in good:
                r.torques(q, np.zeros(6), check_closure=True)
            for q in bad:
                try:
                    r.torques(q, np.zeros(6), check_closure=True)
                    wrong.append(q)
                except ClosureViolation:
                    pass

    threads = [threading.Thread(target=check) for _ in range(4)]
    other = threading.Thread(target=churn)
    other.start()
    try:
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        stop.set()
        other.join()
    assert not wrong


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


def test_the_report_at_a_q_far_from_any_assembly_is_a_named_error(device):
    """With check_closure=False the caller promises an assembled q; given joint values of 1e221 rad it still
    gets a typed error (the report's least squares cannot be formed) or finite torques within the limits."""
    far = device.q_home.copy()
    far[4] = 1.9306065244846193e221
    named = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow inside the arithmetic of such a q
        for r in (WrenchRenderer(device), WrenchRenderer(device, compiled=False)):
            try:
                res = r.solve(far, np.full(6, 100.0))
            except SingularConfigurationError as err:
                assert "is q assembled?" in str(err) or "singular" in str(err)
                named += 1
                continue
            assert np.isfinite(res.motor_torques).all() and np.abs(res.motor_torques).max() <= 0.8
            assert np.isfinite(r.torques(far, np.full(6, 100.0))).all()
    assert named >= 1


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
    for _ in range(5):  # whatever np.empty hands out, a regular pose is never reported singular
        junk = np.full(64, np.nan)
        del junk
        assert fast.terms(device.q_home) is not None


def _singular(device):
    """A configuration whose passive closure Jacobian is singular: every joint at zero (legs folded flat)."""
    q = np.zeros(device.model.nq)
    assert ChainState(device.chain, q).singularity_index < 1e-12
    return q


def test_the_device_s_compiled_calls_are_its_pinocchio_pass(device, rng):
    """Device.handle_jacobian and gravity_torques (compiled) against Device.terms (one Pinocchio pass)."""
    for q in regular_configurations(device, rng, 50):
        ref = device.terms(q)
        np.testing.assert_allclose(device.handle_jacobian(q), ref.J_h, rtol=0, atol=1e-12)
        np.testing.assert_allclose(device.gravity_torques(q), ref.tau_g, rtol=1e-12, atol=1e-13)
    with pytest.raises(SingularConfigurationError):
        device.handle_jacobian(_singular(device), check_closure=False)
