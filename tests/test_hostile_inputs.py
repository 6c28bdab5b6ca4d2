"""Every bad file or argument is a clear NhhError naming the field (never an untyped exception), and the
renderer and the loop survive a fuzz of any input."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import nhh_pin
from nhh_pin import Design, HapticLoop, NhhError, SafetySettings, WrenchRenderer
from nhh_pin.analysis.comparison import load_trajectory
from nhh_pin.control import Spring, VirtualTrocar, VirtualWall, ViscousField

# ------------------------------------------------------------------ design files
HOSTILE_TOML = {
    "base angles a scalar": ("base_angles = 1.0\n", "base_angles"),
    "two base angles": ("base_angles = [1.0, 2.0]\n", "base_angles"),
    "two gravity components": ("gravity = [0.0, -9.81]\n", "gravity"),
    "fractional elbow signs": ("elbow_signs = [1.9, -1.2, 1]\n", "elbow_signs"),
    "boolean elbow sign": ("elbow_signs = [true, -1, 1]\n", "elbow_signs"),
    "negative handle mass": ("handle_mass = -1.0\n", "handle_mass"),
    "nan handle mass": ("handle_mass = nan\n", "handle_mass"),
    "absurd motor torque": ("motor_nominal_torque = 1e308\nmotor_peak_torque = 1e308\n", "motor_nominal_torque"),
    "microscopic drum": ("translation_drum_radius = 1e-300\n", "translation_drum_radius"),
    "millimetres given as metres": ("L1 = 80\nL2 = 80\nL3 = 70\na = 215\nH = 125\n", "millimetres"),
    "a string for a length": ("L1 = 'long'\n", "L1"),
    "a table for a length": ("L1 = {x = 1}\n", "L1"),
    "an unknown key": ("wheel_count = 4\n", "unknown design keys"),
    "not TOML": ("L1 = = 0.08\n", "does not parse"),
    "nested 100000 deep": ("a = " + "[" * 100000 + "]" * 100000 + "\n", "nested"),
    "a bad base convention": ("base_convention = 'diameter'\n", "base_convention"),
    "the cone beyond 80 deg": ("cone_half_angle = 1.5\n", "cone_half_angle"),
}


@pytest.mark.parametrize("name", list(HOSTILE_TOML))
def test_hostile_design_toml_is_a_named_error(name, tmp_path):
    text, match = HOSTILE_TOML[name]
    with pytest.raises(nhh_pin.InvalidDesignError, match=match):
        Design.from_toml(text)
    path = tmp_path / "d.toml"
    path.write_text(text)
    with pytest.raises(nhh_pin.InvalidDesignError, match=match):
        Design.load(path)


def test_design_files_encoding(tmp_path):
    bom = tmp_path / "bom.toml"
    bom.write_bytes("\ufeffL3 = 0.065\n".encode())
    assert Design.load(bom).L3 == 0.065  # a byte-order mark is accepted
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"# r\xe9glage\nL3 = 0.065\n")
    with pytest.raises(nhh_pin.InvalidDesignError, match="UTF-8"):
        Design.load(latin)
    for bad in (None, 3, b"x.toml"):
        with pytest.raises(nhh_pin.InvalidDesignError, match="path"):
            Design.load(bad)
    with pytest.raises(nhh_pin.InvalidDesignError, match="text"):
        Design.from_toml(None)


# ------------------------------------------------------------------ gesture files
HOSTILE_CSV = {
    "a field of 200000 characters": ("time_s,psi_deg,theta_deg\n0,1,2\n1," + "9" * 200_000 + ",3\n", "CSV"),
    "a duplicate column": ("time_s,psi_deg,theta_deg,psi_rad\n0,1,2,3\n1,1,2,3\n", "twice"),
    "a negative translation": ("time_s,psi_deg,theta_deg,T_m\n0,1,2,-5\n1,1,2,0.3\n", "translation T"),
    "a self-rotation of 400 deg": ("time_s,psi_deg,theta_deg,phi_deg\n0,1,2,400\n1,1,2,0\n", "self-rotation"),
    "unquoted garbage": ("time_s,psi_deg,theta_deg\n0,1,2\n1,\"x,2\n", "expected a number|CSV"),
}


@pytest.mark.parametrize("name", list(HOSTILE_CSV))
def test_hostile_gesture_csv_is_a_named_error(name, tmp_path):
    text, match = HOSTILE_CSV[name]
    path = tmp_path / "g.csv"
    path.write_text(text)
    with pytest.raises(nhh_pin.InputError, match=match):
        load_trajectory(path)


def test_gesture_files_encoding(tmp_path):
    ok = "time_s,psi_deg,theta_deg\n0,1,2\n1,1,3\n"
    bom = tmp_path / "bom.csv"
    bom.write_bytes(("\ufeff" + ok).encode())
    assert load_trajectory(bom).t.size == 2
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"\xff\xfe" + ok.encode())
    with pytest.raises(nhh_pin.InputError, match="UTF-8"):
        load_trajectory(bad)
    with pytest.raises(nhh_pin.InputError, match="path"):
        load_trajectory(42)


# ------------------------------------------------------------------ constructors and calls
@pytest.mark.parametrize("make, match", [
    (lambda: VirtualWall(point=[0, 0, 0.3], normal=[1, 0, 0], stiffness=-2000.0), "stiffness"),
    (lambda: VirtualWall(point=[0, 0, 0.3], normal=[1, 0, 0], stiffness="high"), "stiffness"),
    (lambda: VirtualWall(point=[0, 0], normal=[1, 0, 0]), "point"),
    (lambda: VirtualWall(point=[0, 0, 0.3], normal=[[1, 0, 0]]), "normal"),
    (lambda: VirtualWall(point=[0, 0, 0.3], normal=[1, 0, 0], damping=float("nan")), "damping"),
    (lambda: Spring(target_position=[0, 0, 0.3], stiffness=-1.0), "stiffness"),
    (lambda: Spring(target_position=[0, 0, 0.3], target_rotation=np.ones((3, 3))), "target_rotation"),
    (lambda: ViscousField(damping=-5.0), "damping"),
    (lambda: VirtualTrocar(point=[0, 0, 0.2], stiffness=float("inf")), "stiffness"),
    (lambda: SafetySettings(max_force=True), "max_force"),
    (lambda: Design(L1=80.0, L2=80.0, L3=70.0, a=215.0, H=125.0), "millimetres"),
])
def test_bad_constructor_arguments_are_named(make, match):
    with pytest.raises(NhhError, match=match):
        make()


def test_bad_values_at_the_api(device):
    q = device.ik(0.3, 0.2, 0.1, 0.3)
    for F, match in (([1j, 0, 0, 0, 0, 0], "complex|real"), ([True, False, True, False, True, False], "bool|real"),
                     ("1 0 0 0 0 0", "string"), ([1, 0, 0], "shape"), ([np.nan, 0, 0, 0, 0, 0], "finite")):
        with pytest.raises(nhh_pin.InputError, match=match):
            nhh_pin.torques_for_wrench(q, F, device)
    with pytest.raises(nhh_pin.ClosureViolation):  # a q that does not close the loops
        nhh_pin.torques_for_wrench(np.zeros(14), [1, 0, 0, 0, 0, 0], device)
    with pytest.raises(nhh_pin.ClosureViolation):  # a q of another design
        other = nhh_pin.load(Design(L3=0.065))
        nhh_pin.torques_for_wrench(other.ik(0.3, 0.2, 0.1, 0.3), [1, 0, 0, 0, 0, 0], device)
    with pytest.raises(nhh_pin.InputError):
        device.ik("0.3", 0.2, 0.1, 0.3)
    with pytest.raises(nhh_pin.InputError):
        device.fk([True, 1.0, 1.0, 0.3])


# ------------------------------------------------------------------ fuzz: the renderer and the loop
finite_or_not = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                          st.sampled_from([0.0, 1e308, -1e308, 5e-324, 1e12, -1e-12]))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(psi=st.floats(-math.pi, math.pi), cos_t=st.floats(math.cos(math.radians(26)), 1.0),
       phi=st.floats(-0.87, 0.87), T=st.floats(0.22, 0.332), F=st.lists(finite_or_not, min_size=6, max_size=6))
def test_fuzz_the_renderer_never_leaves_its_limits(device, psi, cos_t, phi, T, F):
    renderer = _renderer(device)
    q = device.ik(psi, math.acos(cos_t), phi, T)
    try:
        result = renderer.solve(q, F)
    except nhh_pin.InputError:
        assert not np.all(np.isfinite(F))
        return
    tau = result.motor_torques
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= renderer.limits + 1e-12)
    # one request cannot poison the next: a modest saturated request is solved, not a fallback
    assert renderer.solve(q, [40.0, 0, 0, 0, 0, 0]).status in ("exact", "qp", "gravity_clipped")


_RENDERERS = {}


def _renderer(device):
    if id(device) not in _RENDERERS:
        _RENDERERS[id(device)] = WrenchRenderer(device)
    return _RENDERERS[id(device)]


class _Fuzzed:
    """An environment returning whatever hypothesis drew."""

    def __init__(self):
        self.value = np.zeros(6)

    def wrench(self, state):
        return self.value


readings = st.lists(finite_or_not, min_size=4, max_size=4)
samples = st.lists(st.tuples(readings, st.one_of(st.floats(allow_nan=True), st.just(None)),
                             st.lists(finite_or_not, min_size=6, max_size=6),
                             st.one_of(st.none(), st.lists(finite_or_not, min_size=3, max_size=3))),
                   min_size=1, max_size=25)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stream=samples, jitter=st.floats(0.0, 1.0))
def test_fuzz_the_loop_never_raises_nor_leaves_its_limits(device, stream, jitter):
    env = _Fuzzed()
    loop = HapticLoop(device, env)
    q = device.ik(0.3, 0.2, 0.1, 0.3)
    loop.start(q)
    qa = device.actuated(q)
    prev = np.zeros(4)
    t = 0.0
    for k, (reading, stamp, F, imu) in enumerate(stream):
        env.value = np.asarray(F)
        t = t + 1e-3 if stamp is None else stamp
        with np.errstate(over="ignore", invalid="ignore"):
            enc = qa + jitter * 1e-3 * np.asarray(reading, dtype=float) if k % 2 else reading
        tau = loop.step(enc, t, imu)
        assert tau.shape == (4,) and np.all(np.isfinite(tau))
        assert np.all(np.abs(tau) <= loop.limits + 1e-12)
        assert np.all(np.abs(tau - prev) <= loop.safety.max_torque_step + 1e-12)
        prev = tau
