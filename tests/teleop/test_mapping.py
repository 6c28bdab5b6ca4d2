"""The master-to-slave mapping: fulcrum and natural, scaling, roll, re-indexing, force map."""

import math

import numpy as np
import pinocchio as pin
import pytest

import nhh_pin
from nhh_pin.teleop.mapping import TeleopMapping

TROCAR = np.array([0.5, 0.0, 0.15])
RM0 = pin.exp3(np.array([0.1, -0.2, 0.05]))  # master handle rotation at engagement
RS0 = pin.exp3(np.array([math.pi, 0.1, 0.0]))  # slave tip rotation at engagement (pointing down)


def _mapping(kind="fulcrum", scale=2.0, force_scale=1.0):
    m = TeleopMapping(TROCAR, kind=kind, scale=scale, force_scale=force_scale)
    m.engage(RM0, 0.27, RS0, 0.08)
    return m


def test_engaged_pose_maps_to_the_slave_pose():
    m = _mapping()
    tg = m.target(RM0, 0.27)
    assert np.allclose(tg.rotation, RS0, atol=1e-12)
    assert np.allclose(tg.position, TROCAR + 0.08 * RS0[:, 2], atol=1e-12)


def test_fulcrum_at_1to1_is_the_rigid_instrument(rng):
    """k = 1, fulcrum: the instrument turns with the handle as one rigid body through the pivot."""
    m = _mapping(scale=1.0)
    for _ in range(20):
        dR = pin.exp3(rng.normal(0, 0.3, 3))
        tg = m.target(dR @ RM0, 0.27 - 0.01)
        A = m.A  # master axes -> slave axes, corrected so that A s0 = -d0
        assert np.allclose(tg.rotation, A @ dR @ A.T @ RS0, atol=1e-9)
        assert tg.depth == pytest.approx(0.09)


@pytest.mark.parametrize("kind, sign", [("fulcrum", -1.0), ("natural", 1.0)])
@pytest.mark.parametrize("scale", [1.0, 3.0])
def test_tip_moves_against_or_with_the_hand(kind, sign, scale):
    m = _mapping(kind, scale)
    s0 = RM0[:, 2]
    lateral = np.cross(s0, np.cross([1.0, 0, 0], s0))  # a direction normal to the shaft
    lateral /= np.linalg.norm(lateral)
    angle = 1e-4  # small: the second-order (curvature) terms stay below 1e-9 m
    dR = pin.exp3(angle * np.cross(s0, lateral))  # moves the handle along +lateral
    hand = 0.27 * (dR @ s0 - s0)
    tip = m.target(dR @ RM0, 0.27).position - m.target(RM0, 0.27).position
    A_hand = m.A @ hand
    # the tip moves along -/+ the mapped hand motion by (depth / T) / k
    assert np.allclose(tip, sign * A_hand * (0.08 / 0.27) / scale, rtol=1e-3, atol=2e-9)


def test_scaling_of_angle_depth_and_roll():
    m = _mapping(scale=4.0)
    s0 = RM0[:, 2]
    axis = np.cross(s0, [0, 1.0, 0])
    axis /= np.linalg.norm(axis)
    tg = m.target(pin.exp3(0.4 * axis) @ RM0, 0.27 + 0.04)
    swing = math.acos(np.clip(tg.direction @ RS0[:, 2], -1, 1))
    assert swing == pytest.approx(0.1, abs=1e-12)  # 0.4 rad / 4
    assert tg.depth == pytest.approx(0.08 - 0.01)  # pulled back 40 mm / 4
    # self-rotation by 0.3 rad about the shaft: the instrument rolls 0.3 rad about its outward axis
    roll = m.target(RM0 @ pin.exp3(np.array([0, 0, 0.3])), 0.27)
    rel = RS0.T @ roll.rotation
    assert np.allclose(pin.log3(rel), [0, 0, -0.3], atol=1e-12)


def test_depth_is_clamped():
    m = _mapping(scale=1.0)
    assert m.target(RM0, 0.27 + 0.5).depth == m.min_depth
    assert m.target(RM0, 0.27 - 0.5).depth == m.max_depth


@pytest.mark.parametrize("kind", ["fulcrum", "natural"])
@pytest.mark.parametrize("scale", [1.0, 2.5, 5.0])
def test_force_map_is_power_consistent(kind, scale, rng):
    """F_master . twist_master = k_f F_tip . p_dot_tip, the tip rate by central differences."""
    m = _mapping(kind, scale, force_scale=1.7)
    for _ in range(30):
        Rm = pin.exp3(rng.normal(0, 0.3, 3)) @ RM0
        T = 0.27 + rng.normal(0, 0.01)
        F = rng.normal(0, 3, 3)
        W = m.master_wrench(F, Rm, T)
        w, Td, h = rng.normal(0, 1, 3), rng.normal(0, 0.1), 1e-6
        p1 = m.target(pin.exp3(w * h) @ Rm, T + Td * h).position
        p0 = m.target(pin.exp3(-w * h) @ Rm, T - Td * h).position
        s = Rm[:, 2]
        v_handle = np.cross(w, T * s) + Td * s
        P_master = W[:3] @ v_handle + W[3:] @ w
        P_slave = 1.7 * F @ (p1 - p0) / (2 * h)
        assert P_master == pytest.approx(P_slave, rel=1e-6, abs=1e-9)
        assert abs(W[:3] @ s + 1.7 * (F @ m.target(Rm, T).direction) / scale) < 1e-9  # axial: -k_f F.d / k


def test_no_force_without_contact_and_bad_inputs():
    m = _mapping()
    assert not m.master_wrench(np.zeros(3), RM0, 0.27).any()
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(nhh_pin.InputError, match="scale"):
            TeleopMapping(TROCAR, scale=bad)
    with pytest.raises(nhh_pin.InputError, match="mapping"):
        TeleopMapping(TROCAR, kind="mirror")
    with pytest.raises(nhh_pin.InputError, match="engage"):
        TeleopMapping(TROCAR).target(RM0, 0.27)
