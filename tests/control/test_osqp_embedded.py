"""OSQP's embedded code for the box QP: the Python OSQP's solutions, its own workspace per solver, any n,
and the Python OSQP when no compiler is there."""

import gc
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from helpers import MODULE_SCOPE

from nhh_pin import InputError
from nhh_pin.analysis.comparison import load_trajectory
from nhh_pin.control import WrenchRenderer
from nhh_pin.control.exact_qp import ExactBoxQP, polish_box_qp
from nhh_pin.control.osqp_embedded import EmbeddedBoxQP, SolverBuildError, box_qp, build_library
from nhh_pin.control.wrench_laws import Q_L, Q_LO, Q_PX, Q_Q, Q_SIZE, Q_U, TARGET_CAP, TIE_BREAK
from nhh_pin.model.compiled_terms import pack_terms

BUILD_SOLVER = Path(__file__).resolve().parents[2] / "scripts" / "build_solver.py"


def _python_osqp(n, polishing):
    """The Python OSQP set up as BoxLeastSquares sets it up (the settings the embedded code is built with)."""
    s = osqp.OSQP()
    s.setup(P=sp.csc_matrix(np.triu(np.ones((n, n)))), q=np.zeros(n), A=sp.eye(n, format="csc"), l=-np.ones(n),
            u=np.ones(n), verbose=False, warm_starting=True, polishing=polishing, eps_abs=1e-9, eps_rel=1e-9,
            max_iter=4000, check_termination=5)
    return s


@pytest.fixture(scope=MODULE_SCOPE)
def gesture_problems(device):
    """The box QPs the renderer forms along 2 s of the recorded gesture for requests that saturate motors."""
    r = WrenchRenderer(device)
    g = load_trajectory()
    t = np.arange(0.0, 2.0, 0.005)
    poses = np.stack([np.interp(t, g.t, v) for v in (g.psi, g.theta, g.phi, g.T)], axis=1)
    rng = np.random.default_rng(7)
    out = []
    for k, p in enumerate(poses):
        terms = r.terms(device.ik(*p))
        F = np.r_[rng.normal(0.0, 40.0, 3), rng.normal(0.0, 0.6, 3)] * (1 + 3 * (k % 3))
        buf = np.empty(Q_SIZE)
        if r.laws.qp_prepare(pack_terms(terms), F, r.ratios, r.limits, r.weights, TIE_BREAK, TARGET_CAP, buf):
            continue
        out.append(tuple(buf[a:b].copy() for a, b in ((Q_PX, Q_Q), (Q_Q, Q_L), (Q_L, Q_U), (Q_U, Q_LO))))
    assert len(out) > 300
    return out


def test_embedded_solutions_are_the_python_osqps_without_polishing(gesture_problems):
    """The same sequence (warm starts included) through both: equal to 1e-9 (measured: bit for bit)."""
    emb, ref = EmbeddedBoxQP(polish=False), _python_osqp(4, polishing=False)
    worst, saturated = 0.0, 0
    for Px, q, lb, ub in gesture_problems:
        r = emb.solve_normal(Px, q, lb, ub)
        ref.update(Px=Px, q=q, l=lb, u=ub)
        want = ref.solve(raise_error=False)
        assert r.status == "solved" and int(want.info.status_val) == 1
        assert r.iterations == want.info.iter
        worst = max(worst, float(np.abs(r.x - want.x).max()))
        saturated += bool(np.any(np.isclose(r.x, lb, atol=1e-6) | np.isclose(r.x, ub, atol=1e-6)))
    assert worst <= 1e-9, worst
    assert saturated > 0.5 * len(gesture_problems)  # the problems do have active bounds


def test_polished_solutions_are_the_exact_optimum(gesture_problems):
    """Polished: the exact active-set solution (ExactBoxQP) to 1e-9 of the box; OSQP's own to ~1e-6."""
    emb, exact = EmbeddedBoxQP(), ExactBoxQP()
    raw = EmbeddedBoxQP(polish=False)
    worst, worst_raw = 0.0, 0.0
    for Px, q, lb, ub in gesture_problems:
        want = exact.solve_normal(Px, q, lb, ub)
        assert want.solved
        size = float(np.max(ub - lb))
        worst = max(worst, float(np.abs(emb.solve_normal(Px, q, lb, ub).x - want.x).max()) / size)
        worst_raw = max(worst_raw, float(np.abs(raw.solve_normal(Px, q, lb, ub).x - want.x).max()) / size)
    assert emb.polished == len(gesture_problems)
    assert worst <= 1e-9, worst
    assert worst_raw > worst  # what polishing buys (reported in the README)


def test_the_polish_keeps_osqps_solution_when_its_active_set_is_wrong(rng):
    """A guess of the active set that fails the KKT conditions changes nothing."""
    P = np.array([[2.0, 0.5], [0.5, 1.0]])
    Px, q = np.array([P[0, 0], P[0, 1], P[1, 1]]), np.array([-1.0, 3.0])
    lb, ub = -np.ones(2), np.ones(2)
    x = np.array([0.0, 0.0])  # both taken free: their optimum (2.0, -4.0) is outside the box
    assert not polish_box_qp(Px, q, lb, ub, x)
    np.testing.assert_array_equal(x, [0.0, 0.0])
    x = np.array([0.9, -1.0])  # the second at its lower bound, the first free: x1 = (1 + 0.5) / 2 = 0.75
    assert polish_box_qp(Px, q, lb, ub, x)
    np.testing.assert_allclose(x, [0.75, -1.0], rtol=0, atol=1e-15)
    x = np.array([0.9, 1.0])  # at the upper bound with a gradient pointing into the box: refused
    assert not polish_box_qp(Px, q, lb, ub, x)
    np.testing.assert_array_equal(x, [0.9, 1.0])


def test_each_solver_has_its_own_workspace(gesture_problems):
    """Two solvers of one process: a solve on one changes nothing in the other (no shared warm start)."""
    a, b, fresh = EmbeddedBoxQP(polish=False), EmbeddedBoxQP(polish=False), EmbeddedBoxQP(polish=False)
    P0, P1 = gesture_problems[0], gesture_problems[50]
    a.solve_normal(*P0)
    ra = a.solve_normal(*P1)  # warm-started from P0
    rb = b.solve_normal(*P1)  # cold: b has solved nothing
    rf = fresh.solve_normal(*P1)
    np.testing.assert_array_equal(rb.x, rf.x)
    assert rb.iterations == rf.iterations
    assert ra.iterations != rb.iterations  # the warm start is a's alone
    assert a.library == b.library  # one build, loaded once per solver


def test_five_variables_as_the_python_osqp(rng):
    """n is a parameter (redundant actuation): a 5-motor box QP equals the Python OSQP's, polished or not."""
    emb, raw = EmbeddedBoxQP(5), EmbeddedBoxQP(5, polish=False)
    ref_raw, ref = _python_osqp(5, polishing=False), _python_osqp(5, polishing=True)
    rows, cols = np.array([[i, j] for j in range(5) for i in range(j + 1)]).T
    for _ in range(200):
        A = rng.normal(size=(5, 5)) * 10.0 ** rng.uniform(1, 3)
        P = A.T @ A + 1e-7 * np.eye(5)
        Px, q, ub = P[rows, cols], rng.normal(size=5) * 1e3, rng.uniform(0.1, 1.0, 5)
        r_raw, r = raw.solve_normal(Px, q, -ub, ub), emb.solve_normal(Px, q, -ub, ub)
        ref_raw.update(Px=Px, q=q, l=-ub, u=ub)
        np.testing.assert_allclose(r_raw.x, ref_raw.solve(raise_error=False).x, rtol=0, atol=1e-9)
        ref.update(Px=Px, q=q, l=-ub, u=ub)
        np.testing.assert_allclose(r.x, ref.solve(raise_error=False).x, rtol=0, atol=1e-6)
        g = P @ r.x + q  # KKT of the polished solution, independently
        free = (r.x > -ub) & (r.x < ub)
        assert np.all(np.abs(g[free]) <= 1e-9 * np.abs(P).max())
        assert np.all(g[r.x <= -ub] >= -1e-6) and np.all(g[r.x >= ub] <= 1e-6)


def test_bad_data_is_a_failed_solve_and_forgets_the_warm_start():
    emb = EmbeddedBoxQP()
    good = (np.array([1.0, 0, 1, 0, 0, 1, 0, 0, 0, 1]), np.array([0.5, -0.5, 0.0, 2.0]), -np.ones(4), np.ones(4))
    assert emb.solve_normal(*good).status == "solved"
    bad = [(np.ones(9), *good[1:]), (good[0], np.zeros(3), *good[2:]), (np.full(10, np.nan), *good[1:]),
           (good[0], good[1], np.ones(4), -np.ones(4)), (good[0], good[1], good[2], np.full(4, np.inf))]
    for k, args in enumerate(bad):
        r = emb.solve_normal(*args)
        assert r.status == "failed" and r.iterations == 0 and np.isnan(r.x).all(), k
        assert emb.resets == k + 1
    r = emb.solve_normal(*good)
    assert r.solved
    np.testing.assert_allclose(r.x, [-0.5, 0.5, 0.0, -1.0], rtol=0, atol=1e-12)
    for kwargs in ({"n": 0}, {"n": 2.5}, {"n": True}, {"eps": 0.0}, {"eps": math.nan}, {"max_iter": 0}):
        with pytest.raises(InputError):
            build_library(**kwargs)


def test_the_default_renderer_uses_it(device):
    assert type(WrenchRenderer(device).qp) is EmbeddedBoxQP
    assert type(box_qp(4)) is EmbeddedBoxQP


_FALLBACK = textwrap.dedent("""
    import warnings
    warnings.simplefilter("always", UserWarning)  # every warning issued is printed: "once" is the library's
    import nhh_pin
    from nhh_pin.control import BoxLeastSquares, HapticLoop, Spring, WrenchRenderer
    dev = nhh_pin.load()
    rs = [WrenchRenderer(dev) for _ in range(3)]
    q = dev.ik(0.3, 0.2, 0.1, 0.28)
    loop = HapticLoop(dev, Spring(target_position=dev.pose(q).placement.translation))  # another call site
    assert all(type(r.qp) is BoxLeastSquares for r in [*rs, loop.renderer]), [type(r.qp) for r in rs]
    tau = rs[0].torques(q, [300.0, 0, 0, 0, 0, 0])
    assert abs(tau).max() <= rs[0].limits.max()
    print("python osqp")
""")


@pytest.mark.parametrize("compiler", ["none", "failing"])
def test_without_a_compiler_the_python_osqp_is_used_and_it_says_so_once(tmp_path, compiler):
    """No compiler on the PATH (or one that fails) and an empty cache, runtime warnings as errors: every
    renderer gets the Python OSQP, the build is tried once, one warning is printed."""
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["NHH_PIN_CACHE_DIR"] = str(tmp_path / "cache")
    if compiler == "none":
        env["PATH"] = str(tmp_path / "no-bin")
    else:
        (tmp_path / "bin").mkdir()
        cc = tmp_path / "bin" / "cc"
        cc.write_text("#!/bin/sh\necho cc: broken >&2\necho attempt >> " + str(tmp_path / "attempts") + "\nexit 1\n")
        cc.chmod(0o755)
        env["CC"] = str(cc)
    run = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-c", _FALLBACK], env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip() == "python osqp"
    assert run.stderr.count("SolverFallbackWarning") == 1, run.stderr
    if compiler == "none":
        assert "no C compiler found" in run.stderr
    else:
        assert "cc: broken" in run.stderr  # the compiler's own message
        assert (tmp_path / "attempts").read_text().count("attempt") == 1  # not retried for each renderer
    assert not list((tmp_path / "cache").glob("*/libnhh_box_qp.so")) if (tmp_path / "cache").exists() else True
    old = os.environ.get("PATH")
    os.environ["PATH"] = str(tmp_path / "no-bin")
    try:
        with pytest.raises(SolverBuildError, match="no C compiler"):
            build_library(4, directory=tmp_path / "cache2")
    finally:
        os.environ["PATH"] = old


def test_a_corrupted_library_is_refused_never_loaded(tmp_path):
    """A library whose bytes are not the ones built (a truncated file): a SolverBuildError, no crash."""
    lib = build_library(4, directory=tmp_path)
    assert EmbeddedBoxQP(directory=tmp_path).solve_normal(np.array([1.0, 0, 1, 0, 0, 1, 0, 0, 0, 1]), np.ones(4),
                                                           -np.ones(4), np.ones(4)).solved
    lib.write_bytes(lib.read_bytes()[:20000])
    with pytest.raises(SolverBuildError, match="SHA-256 differs"):
        EmbeddedBoxQP(directory=tmp_path)
    (lib.parent / "build.json").unlink()
    with pytest.raises(SolverBuildError, match="build record"):
        EmbeddedBoxQP(directory=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [lib.parent.name]  # no copies or scratch left


def test_solvers_that_are_dropped_are_unloaded():
    def mapped():
        return sum("nhh_box_qp" in line for line in open("/proc/self/maps"))

    gc.collect()  # solvers of earlier tests on this worker, still in reference cycles, are unloaded first
    keep = EmbeddedBoxQP()
    base = mapped()
    assert base > 0
    for _ in range(50):
        EmbeddedBoxQP().solve_normal(np.array([1.0, 0, 1, 0, 0, 1, 0, 0, 0, 1]), np.ones(4), -np.ones(4), np.ones(4))
    gc.collect()
    assert mapped() == base
    assert keep.solve_normal(np.array([1.0, 0, 1, 0, 0, 1, 0, 0, 0, 1]), np.ones(4), -np.ones(4), np.ones(4)).solved


def test_the_cli_builds_into_the_cache(tmp_path):
    env = dict(os.environ, NHH_PIN_CACHE_DIR=str(tmp_path))
    run = subprocess.run([sys.executable, str(BUILD_SOLVER), "--n", "4", "6"], env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0 and not run.stderr, run.stderr
    assert run.stdout.count(str(tmp_path)) == 2
    assert len(list(tmp_path.glob("osqp-*-n6-*/libnhh_box_qp.so"))) == 1
    help_ = subprocess.run([sys.executable, str(BUILD_SOLVER), "--help"], capture_output=True,
                           text=True, timeout=60)
    assert help_.returncode == 0 and "--n" in help_.stdout
