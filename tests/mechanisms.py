"""Small mechanisms the generic closed-chain tests run on, with their closed-form solutions."""

import math

import numpy as np

A, B, C, D = 0.05, 0.12, 0.10, 0.11  # crank, coupler, rocker, ground [m] (Grashof crank-rocker)


def _link(name, length):
    if length is None:
        return f'<link name="{name}"/>'
    return (f'<link name="{name}"><inertial><origin xyz="{length / 2} 0 0"/><mass value="0.1"/>'
            f'<inertia ixx="1e-5" ixy="0" ixz="0" iyy="{1e-5 + 0.1 * length**2 / 12}" iyz="0" '
            f'izz="{1e-5 + 0.1 * length**2 / 12}"/></inertial></link>')


def _joint(name, kind, parent, child, x):
    lim = '<axis xyz="0 0 1"/><limit lower="-6.3" upper="6.3" effort="1" velocity="1"/>' if kind != "fixed" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{x} 0 0" rpy="0 0 0"/>{lim}</joint>')


def four_bar_urdf(passive: str = "revolute") -> str:
    """A planar four-bar as a tree cut at the coupler-rocker joint; ``passive`` the URDF type of the
    coupler and rocker joints (``"continuous"`` gives Pinocchio's unbounded revolutes, nq = 2)."""
    return "".join([
        '<robot name="fourbar">', _link("ground", None), _link("crank", A), _link("coupler", B), _link("rocker", C),
        _link("coupler_tip", None), _link("rocker_tip", None),
        _joint("crank_joint", "revolute", "ground", "crank", 0),
        _joint("coupler_joint", passive, "crank", "coupler", A),
        _joint("coupler_tip_frame", "fixed", "coupler", "coupler_tip", B),
        _joint("rocker_joint", passive, "ground", "rocker", D),
        _joint("rocker_tip_frame", "fixed", "rocker", "rocker_tip", C),
        "</robot>",
    ])


def four_bar_joint_point(theta: float, branch: float = 1.0) -> np.ndarray:
    """Coupler-rocker joint (x, y) [m] at crank angle ``theta`` by circle intersection (no Pinocchio)."""
    Bp = np.array([A * math.cos(theta), A * math.sin(theta)])
    Dp = np.array([D, 0.0])
    v = Dp - Bp
    dist = np.linalg.norm(v)
    x = (dist**2 + B**2 - C**2) / (2 * dist)
    h = math.sqrt(B**2 - x**2)
    u = v / dist
    return Bp + x * u + branch * h * np.array([-u[1], u[0]])


def four_bar_configuration(model, theta: float, branch: float = 1.0) -> np.ndarray:
    """The assembled configuration of the four-bar ``model`` (revolute joints) at crank angle ``theta``."""
    p = four_bar_joint_point(theta, branch)
    b = np.array([A * math.cos(theta), A * math.sin(theta)])
    q = np.zeros(model.nq)
    q[model.joints[model.getJointId("crank_joint")].idx_q] = theta
    q[model.joints[model.getJointId("coupler_joint")].idx_q] = math.atan2(*(p - b)[::-1]) - theta
    q[model.joints[model.getJointId("rocker_joint")].idx_q] = math.atan2(p[1], p[0] - D)
    return q
