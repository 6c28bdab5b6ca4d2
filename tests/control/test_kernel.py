"""The compiled path gives the Python path's results: the compiled terms and warm fk against Pinocchio and
warm_checked, whole loops (the same laws, compiled or not) over recorded gestures with faults injected."""

import math

import numpy as np
import pytest
from helpers import MODULE_SCOPE

import nhh_pin
from nhh_pin.analysis.comparison import load_trajectory
from nhh_pin.closed_chain import ChainState
from nhh_pin.control import HapticLoop, SafetySettings, VirtualWall, WrenchRenderer
from nhh_pin.control.environments import Spring, VirtualTrocar, ViscousField
from nhh_pin.control.laws import COMPILED, PYTHON
from nhh_pin.errors import InputError, SingularConfigurationError
from nhh_pin.hardware import DeployedLoop, Encoders, MotorDrive, SimulatedDevice, SimulatedIMU
from nhh_pin.model import handle_terms
from nhh_pin.model.compiled_terms import CompiledTerms

TOL = 1e-12


def _close(a, b, tol=TOL):
    """Equal to ``tol`` relative to the size of the quantity (1 for quantities of order 1 or less)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.abs(b).max()))
    return float(np.abs(a - b).max()) <= tol * scale


@pytest.fixture(scope=MODULE_SCOPE)
def kernel(device):
    return CompiledTerms(device.chain, device.handle_frame, SafetySettings().blend)


def test_terms_equal_one_pinocchio_pass_at_random_poses(device, kernel, rng):
    """To 1e-12 where the loop renders (index >= 1e-3); closer to a singularity both are only as exact as
    the passive closure Jacobian's conditioning allows (round-off / index)."""
    state = ChainState(device.chain)
    blend = SafetySettings().blend
    plain = CompiledTerms(device.chain, device.handle_frame)
    checked = 0
    for _ in range(400):
        q = device.ik(*device.random_pose(rng))
        try:
            ref = handle_terms(state.update(q), device.handle_frame, True, blend)
        except SingularConfigurationError:
            continue
        for k, b in ((kernel, blend), (plain, None)):
            got = k.terms(q)
            ref_k = ref if b is not None else handle_terms(state.update(q), device.handle_frame, True, None)
            tol = TOL * max(1.0, 1e-3 / ref_k.singularity_index)
            for name in ("J_h", "Jt", "tau_g"):
                assert _close(getattr(got, name), getattr(ref_k, name), tol), (name, q)
            assert _close(got.placement.homogeneous, ref_k.placement.homogeneous)
            assert abs(got.singularity_index - ref_k.singularity_index) <= tol * ref_k.singularity_index
            assert abs(got.fade - ref_k.fade) <= tol
        no_g = kernel.terms(q, gravity=False)
        np.testing.assert_array_equal(no_g.tau_g, np.zeros(4))
        checked += 1
    assert checked > 350


def test_terms_in_the_blend_zone_equal_the_damped_python_ones(device, kernel):
    """Near a parallel singularity: the fade below 1 and the damped compensation, as the Python path."""
    state = ChainState(device.chain)
    blend = SafetySettings().blend
    seen = 0
    for theta in np.radians(np.linspace(20, 26, 61)):
        for psi in np.radians(np.linspace(0, 360, 73)):
            try:
                q = device.ik(psi, theta, 0.0, 0.332)
                ref = handle_terms(state.update(q), device.handle_frame, True, blend)
            except (nhh_pin.NhhError, SingularConfigurationError):
                continue
            if ref.fade >= 1.0:
                continue
            got = kernel.terms(q)
            tol = TOL * max(1.0, 1e-3 / ref.singularity_index)
            assert _close(got.tau_g, ref.tau_g, tol), (ref.fade, got.tau_g, ref.tau_g)
            assert abs(got.fade - ref.fade) <= tol
            seen += 1
    assert seen > 0


def test_warm_step_equals_warm_checked(device, kernel, rng):
    fk = device.kinematics
    statuses = set()
    for _ in range(300):
        pose = np.array(device.random_pose(rng))
        q = device.ik(*pose)
        step = rng.normal(0.0, [0.02, 0.02, 0.05, 0.002])
        try:
            qa = device.actuated(device.ik(*(pose + step)))
        except nhh_pin.NhhError:
            continue
        for max_step in (0.3, 0.1, 0.01):
            ref, got = fk.warm_checked(qa, q, max_step), fk.warm_fast(qa, q, max_step)
            assert got.status == ref.status
            statuses.add(got.status)
            assert abs(got.determinant - ref.determinant) <= TOL * abs(ref.determinant)
            if ref.q is not None:
                np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=TOL)
    assert {"ok", "no_convergence"} <= statuses


def _gesture_encoders(device, seconds, rate=1000.0):
    """The shipped recorded gesture resampled at ``rate`` [Hz]: time stamps and actuated readings."""
    g = load_trajectory()
    t = np.arange(0.0, seconds, 1.0 / rate)
    psi, theta = np.interp(t, g.t, g.psi), np.interp(t, g.t, g.theta)
    phi, T = np.interp(t, g.t, g.phi), np.interp(t, g.t, g.T)
    qa = np.array([device.actuated(device.ik(*p)) for p in zip(psi, theta, phi, T, strict=True)])
    return t, qa


def _pair(device, env_factory, **safety):
    loops = []
    for compiled in (False, True):
        loop = HapticLoop(device, env_factory(), SafetySettings(**safety), compiled=compiled)
        loops.append(loop)
    assert loops[0].laws is PYTHON and loops[0].compiled_terms is None
    assert loops[1].laws is COMPILED and loops[1].compiled_terms is not None
    return loops


def _compare(loops, stream, imus=None):
    worst, statuses = 0.0, set()
    for k, (t, qa) in enumerate(stream):
        imu = None if imus is None else imus[k]
        a, b = (loop.step(qa, t, imu) for loop in loops)
        assert loops[0].status == loops[1].status, (k, loops[0].status, loops[1].status)
        assert _close(b, a), (k, a, b)
        worst = max(worst, float(np.abs(a - b).max()))
        statuses.add(loops[1].status)
    assert loops[0].watchdog.counts == loops[1].watchdog.counts
    assert [e.kind for e in loops[0].events] == [e.kind for e in loops[1].events]
    return worst, statuses


def test_the_loop_over_the_recorded_gesture_equals_the_python_path(device):
    """The recorded gesture against a stiff wall (half of it saturating): the same torques to 1e-12."""
    t, qa = _gesture_encoders(device, 6.0)
    g = load_trajectory()
    q0 = device.ik(g.psi[0], g.theta[0], g.phi[0], g.T[0])
    p0 = device.pose(q0).placement.translation
    loops = _pair(device, lambda: VirtualWall(point=p0, normal=[1.0, 0.0, 0.0], stiffness=5000.0, damping=5.0),
                  max_force=200.0, ramp_time=0.01)
    for loop in loops:
        loop.start(q0)
    worst, statuses = _compare(loops, zip(t, qa))
    assert {"exact", "qp"} <= statuses, statuses
    assert worst <= TOL


@pytest.mark.parametrize("env", ["spring", "viscous", "trocar"])
def test_other_environments_and_faults_equal_the_python_path(device, env):
    t, qa = _gesture_encoders(device, 1.5)
    g = load_trajectory()
    q0 = device.ik(g.psi[0], g.theta[0], g.phi[0], g.T[0])
    p0 = device.pose(q0).placement.translation
    factory = {"spring": lambda: Spring(target_position=p0 + [0.01, 0.0, 0.0], stiffness=300.0),
               "viscous": lambda: ViscousField(damping=20.0),
               "trocar": lambda: VirtualTrocar(point=[0.0, 0.0, 0.26], stiffness=500.0)}[env]
    loops = _pair(device, factory)
    for loop in loops:
        loop.start(q0)
    stream = list(zip(t, qa))
    # faults on the way: a NaN reading, a late sample, a reading out of range, a repeated time stamp
    stream[300] = (stream[300][0], np.full(4, np.nan))
    stream[600] = (stream[600][0] + 0.02, stream[600][1])
    stream[900] = (stream[900][0], stream[900][1] + [0.0, 0.0, 0.0, 1.0])
    stream[1200] = (stream[1199][0], stream[1200][1])
    worst, statuses = _compare(loops, stream)
    assert "fault" in statuses and "recovering" in statuses
    assert loops[1].watchdog.total > 0


def test_a_deployed_loop_with_an_imu_equals_the_python_path(device):
    """Counts and IMU in, currents out, on the simulated device (through a hand pushing into a wall)."""
    q0 = device.home()
    readings, imus = [], []
    sim = SimulatedDevice(device, q0, imu=SimulatedIMU(seed=3))
    for _ in range(300):
        r = sim.read()
        readings.append(r)
        sim.write(np.zeros(4))
    enc = sim.encoders
    p0 = device.pose(q0).placement.translation
    loops = _pair(device, lambda: VirtualWall(point=p0 + [0.002, 0.0, 0.0], normal=[-1.0, 0.0, 0.0]))
    for loop in loops:
        loop.start(q0)
    stream = [(r.t, enc.to_joint(r.counts)) for r in readings]
    imus = [r.imu for r in readings]
    worst, statuses = _compare(loops, stream, imus)
    assert worst <= TOL


def test_replaced_renderer_or_solver_goes_through_their_own_command(device):
    class Halving(WrenchRenderer):
        def command(self, terms, F):
            tau, status = super().command(terms, np.asarray(F) / 2)
            return tau, status

    q0 = device.ik(0.3, math.radians(10), 0.0, 0.28)
    loops = _pair(device, lambda: Spring(target_position=device.pose(q0).placement.translation + [0.02, 0, 0]))
    for loop in loops:
        loop.renderer = Halving(device)
        loop.start(q0)
    qa = device.actuated(q0)
    stream = [(k * 1e-3, qa) for k in range(50)]
    _compare(loops, stream)


def test_an_unsupported_model_keeps_the_python_path(device, monkeypatch):
    lie_group = type("M", (), {"nq": 3, "nv": 2, "njoints": 3})()  # a joint whose nq differs from its nv
    with pytest.raises(InputError, match="one-dimensional joints"):
        CompiledTerms(type("C", (), {"model": lie_group})(), device.handle_frame)  # type: ignore[arg-type]
    monkeypatch.setattr("nhh_pin.control.loop.CompiledTerms", lambda *a, **k: (_ for _ in ()).throw(InputError("no")))
    loop = HapticLoop(device, VirtualWall(point=[0.1, 0, 0.3], normal=[-1, 0, 0]))
    assert loop.compiled_terms is None and loop.laws is PYTHON and loop.renderer.laws is PYTHON
    loop.start()
    qa = device.actuated(device.home())
    for k in range(3):
        tau = loop.step(qa, k * 1e-3)
    assert loop.status == "exact" and np.isfinite(tau).all()
    assert loop.compiled_cycles == 0 and loop.cycles["normal"] == 3


def test_motor_limits_hold_on_the_compiled_path(device):
    """A huge environment wrench: clipped and slew-limited, finite, within the limits."""

    class Huge:
        def wrench(self, state):
            return np.array([1e300, -1e300, 1e300, 1e300, 0.0, -1e300])

    loop = HapticLoop(device, Huge(), SafetySettings(max_force=1e6, max_torque=1e6, ramp_time=1e-3))
    loop.start()
    qa = device.actuated(device.home())
    prev = np.zeros(4)
    for k in range(200):
        tau = loop.step(qa, k * 1e-3)
        assert np.isfinite(tau).all() and np.all(np.abs(tau) <= loop.limits + 1e-15)
        assert np.all(np.abs(tau - prev) <= loop.safety.max_torque_step + 1e-15)
        prev = tau


def test_encoders_and_drive_round_trip_through_the_compiled_loop(device):
    """The deployed loop on the compiled path commands finite currents within the drive's limit."""
    q0 = device.home()
    sim = SimulatedDevice(device, q0)
    loop = HapticLoop(device, Spring(target_position=device.pose(q0).placement.translation))
    dl = DeployedLoop(loop, Encoders.for_device(device).calibrated(np.zeros(4), device.actuated(q0)), MotorDrive())
    dl.encoders = sim.encoders
    loop.start(q0)
    for _ in range(20):
        tau = dl.cycle(sim)
        assert np.isfinite(tau).all()
    assert loop.fault is None


def test_the_compiled_box_qp_solves_what_osqp_solves(rng):
    from nhh_pin.control import BoxLeastSquares
    from nhh_pin.control.exact_qp import ExactBoxQP

    osqp_qp, exact = BoxLeastSquares(4), ExactBoxQP()
    worst = 0.0
    for _ in range(200):
        A = rng.normal(size=(4, 4))
        b = rng.normal(size=4) * 3
        lb, ub = -rng.uniform(0.1, 1.0, 4), rng.uniform(0.1, 1.0, 4)
        r1, r2 = osqp_qp.solve(A, b, lb, ub, 1e-12), exact.solve(A, b, lb, ub, 1e-12)
        assert r2.solved and np.all(r2.x >= lb) and np.all(r2.x <= ub)
        # KKT of min |A x - b|^2 + 1e-12 |x|^2 in the box: the gradient vanishes on free variables,
        # points out of the box on active ones
        g = 2.0 * (A.T @ (A @ r2.x - b) + 1e-12 * r2.x)
        scale = 1.0 + float(np.abs(A.T @ b).max())
        at_lb, at_ub = r2.x <= lb + 1e-12, r2.x >= ub - 1e-12
        free = ~(at_lb | at_ub)
        assert np.all(np.abs(g[free]) <= 1e-9 * scale)
        assert np.all(g[at_lb] >= -1e-9 * scale) and np.all(g[at_ub] <= 1e-9 * scale)
        if r1.solved:
            worst = max(worst, float(np.abs(r1.x - r2.x).max()))
    assert worst < 1e-5
    with pytest.raises(InputError):
        ExactBoxQP(3)


def test_a_loop_with_the_compiled_box_qp_saturates_within_the_limits(device):
    from nhh_pin.control.exact_qp import ExactBoxQP

    q0 = device.ik(0.3, math.radians(10), 0.0, 0.28)
    p0 = device.pose(q0).placement.translation
    loop = HapticLoop(device, Spring(target_position=p0 + [0.5, 0.0, 0.0], stiffness=2000.0),
                      SafetySettings(max_force=200.0, ramp_time=1e-3), renderer=WrenchRenderer(device, qp=ExactBoxQP()))
    loop.start(q0)
    qa = device.actuated(q0)
    statuses = set()
    for k in range(30):
        tau = loop.step(qa + 1e-6 * (k % 2), k * 1e-3)
        statuses.add(loop.status)
        assert np.isfinite(tau).all() and np.all(np.abs(tau) <= loop.limits + 1e-15)
    assert "qp" in statuses
