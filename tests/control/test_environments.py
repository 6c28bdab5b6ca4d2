"""Environments against independent physics: finite differences, virtual work, their laws; every field validated."""

import math
import re

import numpy as np
import pinocchio as pin
import pytest

from nhh_pin.control import HandleState, Spring, TorsionWall, VirtualTrocar, VirtualWall, ViscousField
from nhh_pin.control.stiffness import declared_impedance
from nhh_pin.errors import InputError


def _state(rng, p=None, R=None, v=None, w=None):
    """A handle state with a random pose and twist (only what the environments read)."""
    p = rng.normal(size=3) * 0.1 if p is None else np.asarray(p, float)
    R = pin.exp3(rng.normal(size=3)) if R is None else np.asarray(R, float)
    v = rng.normal(size=3) * 0.2 if v is None else np.asarray(v, float)
    w = rng.normal(size=3) if w is None else np.asarray(w, float)
    return HandleState(0.0, np.zeros(14), np.zeros(4), np.zeros(4), p, R, v, w)


# ---------------------------------------------------------------------------- validation
FIELDS = [
    (VirtualWall, {"point": [0, 0, 0.3], "normal": [0, 0, 1]}, "stiffness", "N/m"),
    (VirtualWall, {"point": [0, 0, 0.3], "normal": [0, 0, 1]}, "damping", "N s/m"),
    (Spring, {"target_position": [0, 0, 0.3]}, "stiffness", "N/m"),
    (Spring, {"target_position": [0, 0, 0.3]}, "damping", "N s/m"),
    (Spring, {"target_position": [0, 0, 0.3]}, "rotational_stiffness", "N m/rad"),
    (Spring, {"target_position": [0, 0, 0.3]}, "rotational_damping", "N m s/rad"),
    (ViscousField, {}, "damping", "N s/m"),
    (ViscousField, {}, "rotational_damping", "N m s/rad"),
    (VirtualTrocar, {"point": [0, 0, 0.1]}, "stiffness", "N/m"),
    (VirtualTrocar, {"point": [0, 0, 0.1]}, "damping", "N s/m"),
    (TorsionWall, {"reference_rotation": np.eye(3)}, "rotational_stiffness", "N m/rad"),
    (TorsionWall, {"reference_rotation": np.eye(3)}, "rotational_damping", "N m s/rad"),
]


@pytest.mark.parametrize("cls, base, field, unit", FIELDS, ids=[f"{c.__name__}.{f}" for c, _, f, _ in FIELDS])
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, True, "5", None])
def test_every_parameter_is_validated_with_its_name_and_unit(cls, base, field, unit, bad):
    expected = re.escape(f"{cls.__name__}.{field}: expected a finite non-negative value [{unit}], got {bad!r}")
    with pytest.raises(InputError, match=f"^{expected}$"):
        cls(**base, **{field: bad})


@pytest.mark.parametrize("cls, base, field, unit", FIELDS, ids=[f"{c.__name__}.{f}" for c, _, f, _ in FIELDS])
def test_accepted_parameters_become_floats(cls, base, field, unit):
    for good in (0, 0.0, 3):  # zero is allowed (no stiffness, no damping)
        env = cls(**base, **{field: good})
        assert type(getattr(env, field)) is float and getattr(env, field) == float(good)


@pytest.mark.parametrize("cls, name, kwargs", [
    (VirtualWall, "VirtualWall.point", {"point": [0, 0], "normal": [0, 0, 1]}),
    (Spring, "Spring.target_position", {"target_position": [0, np.nan, 0]}),
    (VirtualTrocar, "VirtualTrocar.point", {"point": "here"}),
])
def test_points_are_validated(cls, name, kwargs):
    with pytest.raises(InputError, match=re.escape(f"{name}: expected 3 finite numbers [m], got")):
        cls(**kwargs)


def test_wall_normal_and_spring_rotation_are_validated():
    for n in ([0, 0, 0], [1, np.nan, 0], [1, 0], "up", None):
        with pytest.raises(InputError, match=r"^VirtualWall\.normal: expected a finite non-zero vector"):
            VirtualWall(point=[0, 0, 0.3], normal=n)
    assert np.allclose(VirtualWall(point=[0, 0, 0.3], normal=[0, 0, 5]).normal, [0, 0, 1])
    for R in (np.eye(3) * 2, np.ones((3, 3)), np.eye(2), np.full((3, 3), np.nan)):
        with pytest.raises(InputError, match=r"^Spring\.target_rotation: expected a rotation matrix \(3, 3\)"):
            Spring(target_position=[0, 0, 0.3], target_rotation=R)


# ---------------------------------------------------------------------------- laws
def test_wall_pushes_by_depth_and_damps_only_inside(rng):
    wall = VirtualWall(point=[0.1, 0.0, 0.3], normal=[-1.0, 0.0, 0.0], stiffness=2000.0, damping=5.0)
    outside = _state(rng, p=[0.09, 0.0, 0.3], v=[0.5, 0, 0])
    assert wall.penetration(outside.position) == 0.0 and not wall.wrench(outside).any()
    inside = _state(rng, p=[0.103, 0.01, 0.29], v=[0.2, 0.1, 0.0])  # 3 mm in, moving further in at 0.2 m/s
    F = wall.wrench(inside)
    assert wall.penetration(inside.position) == pytest.approx(0.003, abs=1e-15)
    np.testing.assert_allclose(F, [-(2000.0 * 0.003 + 5.0 * 0.2), 0, 0, 0, 0, 0], atol=1e-12)
    leaving_fast = _state(rng, p=[0.1001, 0, 0.3], v=[-1.0, 0, 0])  # damping would pull: the wall never pulls
    assert not wall.wrench(leaving_fast).any()


def test_spring_and_viscous_field_laws(rng):
    R_target = pin.exp3(np.array([0.1, -0.2, 0.3]))
    spring = Spring(target_position=[0.0, 0.1, 0.3], stiffness=200.0, damping=2.0, target_rotation=R_target,
                    rotational_stiffness=0.5, rotational_damping=0.005)
    st = _state(rng)
    F = spring.wrench(st)
    np.testing.assert_allclose(F[:3], 200.0 * (np.array([0.0, 0.1, 0.3]) - st.position) - 2.0 * st.linear_velocity)
    # the torque turns the handle towards the target: rotating by a small step along it reduces the angle
    step = pin.exp3(1e-4 * (F[3:] + 0.005 * st.angular_velocity))
    angle = np.linalg.norm(pin.log3(R_target @ st.rotation.T))
    assert np.linalg.norm(pin.log3(R_target @ (step @ st.rotation).T)) < angle
    np.testing.assert_allclose(pin.exp3((F[3:] + 0.005 * st.angular_velocity) / 0.5) @ st.rotation, R_target, atol=1e-12)
    assert not Spring(target_position=[0, 0, 0.3]).wrench(st)[3:].any()  # no target orientation: no torque
    vf = ViscousField(damping=5.0, rotational_damping=0.01)
    np.testing.assert_allclose(vf.wrench(st), np.r_[-5.0 * st.linear_velocity, -0.01 * st.angular_velocity])


def test_trocar_spring_pulls_the_shaft_line_through_the_point(rng):
    trocar = VirtualTrocar(point=[0.02, -0.01, 0.12], stiffness=500.0, damping=0.0)
    for _ in range(20):
        st = _state(rng, v=np.zeros(3), w=np.zeros(3))
        F = trocar.wrench(st)
        s, p = st.shaft_axis, st.position
        # the closest point of the line, by minimising the distance numerically over the line parameter
        lam = np.linspace(-1.0, 1.0, 200001)
        pts = p + np.outer(lam, s)
        r = pts[np.argmin(np.linalg.norm(pts - trocar.point, axis=1))]
        np.testing.assert_allclose(F[:3], 500.0 * (trocar.point - r), atol=500.0 * 2e-5)
        assert abs(F[:3] @ s) < 1e-10  # perpendicular to the shaft


def test_trocar_damping_acts_on_the_velocity_of_the_shaft_point_at_the_trocar(rng):
    """The shaft is a rigid body: the point at the trocar moves at v + w x (r - p); finite differences of a rigid motion."""
    k, c = 500.0, 2.0
    trocar = VirtualTrocar(point=[0.02, -0.01, 0.12], stiffness=k, damping=c)
    dt = 1e-7
    for _ in range(20):
        st = _state(rng)
        s, p, R = st.shaft_axis, st.position, st.rotation
        r = p + s * float((trocar.point - p) @ s)
        body = R.T @ (r - p)  # that material point of the shaft, in the handle frame
        p1, R1 = p + st.linear_velocity * dt, pin.exp3(st.angular_velocity * dt) @ R
        p0, R0 = p - st.linear_velocity * dt, pin.exp3(-st.angular_velocity * dt) @ R
        v_r = ((p1 + R1 @ body) - (p0 + R0 @ body)) / (2 * dt)
        v_perp = v_r - s * (v_r @ s)
        F = trocar.wrench(st)
        np.testing.assert_allclose(F[:3], k * (trocar.point - r) - c * v_perp, rtol=1e-6, atol=1e-8)


def test_trocar_wrench_is_the_force_at_the_trocar_point_transported_to_the_handle(rng):
    """Virtual work: the wrench at the handle does the power of the force at the shaft point, for any twist."""
    trocar = VirtualTrocar(point=[0.02, -0.01, 0.12], stiffness=500.0, damping=2.0)
    for _ in range(20):
        st = _state(rng)
        F = trocar.wrench(st)
        s, p = st.shaft_axis, st.position
        r = p + s * float((trocar.point - p) @ s)
        v, w = rng.normal(size=3), rng.normal(size=3)  # any virtual twist of the handle
        assert F[:3] @ v + F[3:] @ w == pytest.approx(F[:3] @ (v + np.cross(w, r - p)), rel=1e-12, abs=1e-12)


# ---------------------------------------------------------------------------- the stop about the shaft
def _about_shaft(R_ref, theta):
    """``R_ref`` turned by ``theta`` about its own z axis (the shaft), written out (not through pin.exp3)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.asarray(R_ref) @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_a_torsion_wall_pushes_about_the_shaft_by_its_depth_and_damps_only_inside(rng):
    R_ref = pin.exp3(rng.normal(size=3))
    wall = TorsionWall(R_ref, angle=0.05, rotational_stiffness=12.0, rotational_damping=0.2)
    assert declared_impedance(wall).rotational_stiffness == 12.0 and declared_impedance(wall).stiffness is None
    assert declared_impedance(wall).rotational_damping == 0.2
    for side in (1, -1):
        wall = TorsionWall(R_ref, angle=0.05 * side, rotational_stiffness=12.0, rotational_damping=0.2, side=side)
        outside = _about_shaft(R_ref, 0.07 * side)
        assert wall.penetration(outside) == 0.0
        assert not wall.wrench(_state(rng, R=outside)).any()
        R = _about_shaft(R_ref, 0.02 * side)   # 30 mrad inside, turning further in at 0.5 rad/s
        axis = R[:, 2]
        spin = -0.5 * side * axis + np.cross(axis, rng.normal(size=3))   # plus a tilt the wall ignores
        F = wall.wrench(_state(rng, R=R, w=spin))
        assert wall.penetration(R) == pytest.approx(0.03, abs=1e-12)
        np.testing.assert_allclose(F[:3], 0.0)
        np.testing.assert_allclose(F[3:], side * (12.0 * 0.03 + 0.2 * 0.5) * axis, atol=1e-12)
        leaving = _state(rng, R=_about_shaft(R_ref, 0.049 * side), w=10.0 * side * axis)
        assert not wall.wrench(leaving).any()   # the damper would pull: the wall never pulls


def test_a_torsion_walls_torque_is_minus_the_gradient_of_its_energy(rng):
    """Virtual work: for a rotation exp(h e_i) R, tilts included, the wall's torque along e_i is -dU/dh of
    U = k depth^2 / 2 (central differences of the energy, not of the law); upright, that torque is about the shaft."""
    R_ref = pin.exp3(rng.normal(size=3))
    wall = TorsionWall(R_ref, angle=0.1, rotational_stiffness=7.0, side=1)
    h = 1e-6

    def energy(R):
        return 0.5 * 7.0 * wall.penetration(R) ** 2
    for theta, tilt in ((-0.3, 0.0), (0.0, 0.4), (0.06, 0.8), (0.099, 0.2), (0.05, 1.2)):
        R = pin.exp3(tilt * np.array([1.0, 0.0, 0.0])) @ _about_shaft(R_ref, theta)   # a tilt about a base axis
        torque = wall.wrench(_state(rng, R=R, w=np.zeros(3)))[3:]
        fd = [-(energy(pin.exp3(h * e) @ R) - energy(pin.exp3(-h * e) @ R)) / (2 * h) for e in np.eye(3)]
        np.testing.assert_allclose(torque, fd, rtol=1e-6, atol=1e-8)
    upright = _about_shaft(R_ref, 0.02)
    np.testing.assert_allclose(np.cross(wall.wrench(_state(rng, R=upright, w=np.zeros(3)))[3:], upright[:, 2]), 0.0,
                               atol=1e-12)


def test_a_torsion_wall_gives_back_no_energy_over_a_closed_path_of_tilts_and_turns(rng):
    """The work of the wall's torque over a loop (tilt, turn in, tilt back, turn out) inside the wall, by the
    midpoint rule on 4000 steps, is zero to the rule's error (a torque about the shaft itself does ~10 mJ over it)."""
    R_ref = pin.exp3(rng.normal(size=3))
    wall = TorsionWall(R_ref, angle=0.3, rotational_stiffness=11.0)
    a, b = 0.6, 0.25   # [rad] tilt about a base axis, turn about the shaft
    n = 1000
    s_ = np.linspace(0.0, 1.0, n + 1)
    path = ([(a * t, 0.0) for t in s_] + [(a, b * t) for t in s_] + [(a * (1 - t), b) for t in s_]
            + [(0.0, b * (1 - t)) for t in s_])

    def R(tilt, turn):   # tilted about the reference's own x axis, then turned about its shaft
        return pin.exp3(tilt * R_ref[:, 0]) @ _about_shaft(R_ref, turn)
    work = 0.0
    for (t0, u0), (t1, u1) in zip(path[:-1], path[1:]):
        R0, R1 = R(t0, u0), R(t1, u1)
        delta = pin.log3(R1 @ R0.T)   # base-frame rotation of the step
        Rm = pin.exp3(0.5 * delta) @ R0
        work += float(wall.wrench(_state(rng, R=Rm, w=np.zeros(3)))[3:] @ delta)
    assert wall.penetration(R(a, 0.0)) > 0 and wall.penetration(R(0.0, b)) > 0   # inside all along
    assert abs(work) < 1e-7


def test_a_torsion_wall_refuses_a_non_finite_state_and_keeps_its_own_reference(rng):
    wall_R = np.eye(3)
    wall = TorsionWall(wall_R, angle=0.1, rotational_stiffness=5.0, rotational_damping=0.1)
    wall_R[0, 0] = 5.0   # the caller's array changed: not the wall's
    assert wall.penetration(np.eye(3)) == pytest.approx(0.1)
    with pytest.raises(InputError, match="rotation"):
        wall.wrench(_state(rng, R=np.full((3, 3), np.nan)))
    with pytest.raises(InputError, match="angular velocity"):
        wall.wrench(_state(rng, R=np.eye(3), w=[0.0, 0.0, np.nan]))


@pytest.mark.parametrize("kwargs, match", [
    ({"reference_rotation": np.diag([1.0, 1.0, -1.0])}, "rotation matrix"),
    ({"reference_rotation": np.ones((3, 3))}, "rotation matrix"),
    ({"reference_rotation": [[np.nan] * 3] * 3}, "rotation matrix"),
    ({"reference_rotation": "eye"}, "rotation matrix"),
    ({"reference_rotation": np.eye(3), "angle": math.nan}, "angle"),
    ({"reference_rotation": np.eye(3), "angle": 4.0}, "angle"),
    ({"reference_rotation": np.eye(3), "side": 0}, "side"),
    ({"reference_rotation": np.eye(3), "side": True}, "side"),
    ({"reference_rotation": np.eye(3), "side": 1.0}, "side"),
    ({"reference_rotation": np.eye(3), "side": np.array([1, 1])}, "side"),
])
def test_a_torsion_walls_fields_are_validated(kwargs, match):
    with pytest.raises(InputError, match=match):
        TorsionWall(**kwargs)
