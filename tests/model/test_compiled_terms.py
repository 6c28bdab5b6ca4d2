"""The compiled handle terms are a second implementation of Pinocchio's: compared at states across the whole
configuration space (assembled poses over the workspace, leg folds, parallel-singular surfaces, configurations
that close no loop, other gravity directions), not only along recorded gestures."""

import math

import numpy as np
import pinocchio as pin
import pytest

from nhh_pin.closed_chain import ChainState
from nhh_pin.control import SafetySettings
from nhh_pin.errors import SingularConfigurationError
from nhh_pin.model import handle_terms
from nhh_pin.model.compiled_terms import O_RES, CompiledTerms


def _compare(ct, state, frame, q, blend, rel):
    """Every output of the compiled terms against one Pinocchio pass, to ``rel`` scaled by the conditioning."""
    ref = handle_terms(state.update(q), frame, True, blend)
    code, out = ct.evaluate(q)
    assert code == 0, q
    got = ct.unpack(out)
    tol = rel * max(1.0, 1e-3 / ref.singularity_index)
    for name in ("J_h", "Jt", "tau_g"):
        a, b = getattr(got, name), getattr(ref, name)
        assert np.abs(a - b).max() <= tol * max(1.0, np.abs(b).max()), (name, q)
    np.testing.assert_allclose(got.placement.homogeneous, ref.placement.homogeneous, atol=1e-12)
    assert abs(got.singularity_index - ref.singularity_index) <= tol * ref.singularity_index
    assert abs(got.fade - ref.fade) <= tol
    assert abs(out[O_RES] - state.residual_norm) <= 1e-12 * max(1.0, state.residual_norm)
    return ref.singularity_index


@pytest.fixture(scope="module")
def blend():
    return SafetySettings().blend


def test_configurations_that_close_no_loop(device, rng, blend):
    """Random joint values within the limits: the kinematics of the tree and the closures' first-order terms
    are defined anywhere, and both implementations must agree anywhere."""
    ct = CompiledTerms(device.chain, device.handle_frame, blend)
    state = ChainState(device.chain)
    lo, hi = device.lower, device.upper
    compared = 0
    for _ in range(300):
        q = rng.uniform(lo, hi)
        state.update(q)
        try:
            _ = state.passive_inverse
        except SingularConfigurationError:
            continue
        if state.singularity_index < 1e-9:
            continue
        _compare(ct, state, device.handle_frame, q, blend, 1e-11)
        compared += 1
    assert compared > 250


def test_leg_folds_and_the_rim_of_the_workspace(device, rng, blend):
    """Poses where a leg is nearly folded or stretched (its elbow near 0 or pi) and the cone's rim, where the
    passive closure Jacobian loses rank: the same terms, to what the conditioning allows."""
    ct = CompiledTerms(device.chain, device.handle_frame, blend)
    state = ChainState(device.chain)
    elbows = [device.joint_names.index(f"leg{k}_elbow") for k in (1, 2, 3)]
    near_fold = worst_index = 0
    w = device.design.workspace
    for _ in range(3000):
        psi = rng.uniform(-math.pi, math.pi)
        theta = rng.uniform(0.0, w.cone_half_angle)
        phi = rng.uniform(-w.self_rotation_max, w.self_rotation_max)
        try:
            q = device.ik(psi, theta, phi, rng.uniform(*w.stroke_range))
        except Exception:  # noqa: BLE001 - beyond the reach of a leg: not a state to compare
            continue
        angle = np.abs(((q[elbows] + math.pi) % (2 * math.pi)) - math.pi)
        folded = angle.min() < math.radians(10) or angle.max() > math.radians(170)
        rim = theta > w.cone_half_angle - math.radians(2)
        if not (folded or rim):
            continue
        state.update(q)
        if state.singularity_index < 1e-9:
            continue
        index = _compare(ct, state, device.handle_frame, q, blend, 1e-11)
        near_fold += folded
        worst_index = min(worst_index or 1.0, index)
    assert near_fold > 20 and worst_index < 1e-3  # folds reached, and poses next to a singular surface


def test_next_to_a_parallel_singular_surface(device, blend):
    """Along a line of poses through a singular root on the rim: index down to 1e-7, damped gravity blended in."""
    ct = CompiledTerms(device.chain, device.handle_frame, blend)
    state = ChainState(device.chain)
    w = device.design.workspace
    psis = np.radians(np.linspace(0.0, 360.0, 721))
    indices = []
    for psi in psis:
        try:
            q = device.ik(psi, w.cone_half_angle, 0.0, 0.332)
        except Exception:  # noqa: BLE001 - beyond reach
            continue
        state.update(q)
        if state.singularity_index < 1e-9:
            continue
        indices.append(_compare(ct, state, device.handle_frame, q, blend, 1e-11))
    assert min(indices) < 1e-5 and len(indices) > 600


@pytest.mark.parametrize("gravity", [[0.0, 0.0, -9.81], [9.81, 0.0, 0.0], [0.0, -6.9, -6.9]],
                         ids=["upright", "on its side", "tilted 45 deg"])
def test_other_gravity_directions(device, rng, blend, gravity):
    """The device mounted otherwise: the model's gravity changed in place is what both read."""
    model = device.model
    saved = model.gravity.copy()
    try:
        model.gravity = pin.Motion(np.array(gravity), np.zeros(3))
        ct = CompiledTerms(device.chain, device.handle_frame, blend)
        state = ChainState(device.chain)
        for _ in range(30):
            q = device.ik(*device.random_pose(rng))
            state.update(q)
            if state.singularity_index < 1e-6:
                continue
            _compare(ct, state, device.handle_frame, q, blend, 1e-11)
    finally:
        model.gravity = saved


def test_a_singular_passive_jacobian_is_reported_not_inverted(device):
    ct = CompiledTerms(device.chain, device.handle_frame)
    code, _ = ct.evaluate(np.zeros(device.model.nq))  # every joint at zero: the legs folded flat
    assert code in (1, 3)
    with pytest.raises(SingularConfigurationError):
        ct.terms(np.zeros(device.model.nq))
