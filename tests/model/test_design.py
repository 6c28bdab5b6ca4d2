import math

import numpy as np
import pytest

from nhh_pin import Design, InvalidDesignError


def test_default_is_the_paper_optimum():
    d = Design.paper()
    assert d == Design()
    np.testing.assert_allclose(d.design_vector, [0.080, 0.080, 0.070, 0.215, 0.125])
    assert math.degrees(d.cone_half_angle) == pytest.approx(26.0)
    assert d.stroke == pytest.approx(0.112)
    assert (d.revolute_capstan_ratio, d.translation_capstan_ratio, d.motor_nominal_torque) == (4.1, 3.4, 0.8)


def test_section_radius_is_61_mm():
    # Eq. 1: r = H tan(alpha), the paper's 61 mm
    assert Design().section_radius * 1000 == pytest.approx(61.0, abs=0.1)


def test_base_conventions():
    assert Design().base_radius == pytest.approx(0.215 / math.sqrt(3))
    # with "a" as the circumradius the 61 mm workspace is not reachable with L1 = L2 = 80 mm
    with pytest.raises(InvalidDesignError, match="not reachable"):
        Design(base_convention="circumradius")


def test_toml_round_trip(tmp_path):
    d = Design(L3=0.065, elbow_signs=(-1, -1, -1), gravity=(0.0, -9.81, 0.0), stroke_offset=0.23)
    path = tmp_path / "design.toml"
    d.save(path)
    back = Design.load(path)
    assert back == d
    assert Design.from_toml(Design().to_toml()) == Design()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(L1=-0.08), "L1"),
        (dict(L2=float("nan")), "L2"),
        (dict(H=float("inf")), "H"),
        (dict(L1=0.02, L2=0.02), "not reachable"),
        (dict(elbow_signs=(1, 0, 1)), "elbow_signs"),
        (dict(base_convention="diameter"), "base_convention"),
        (dict(cone_half_angle=math.radians(85)), "cone_half_angle"),
        (dict(motor_peak_torque=0.5), "motor_peak_torque"),
        (dict(stroke_offset=0.15), "stroke_offset"),
        (dict(handle_mass=0.0), "handle_mass"),
        (dict(gravity=(0.0, float("nan"), 0.0)), "gravity"),
    ],
)
def test_invalid_values_raise(kwargs, match):
    with pytest.raises(InvalidDesignError, match=match):
        Design(**kwargs)


def test_bad_toml_raises(tmp_path):
    with pytest.raises(InvalidDesignError, match="unknown design keys"):
        Design.from_toml("L1 = 0.08\nwheel_count = 4\n")
    with pytest.raises(InvalidDesignError, match="does not parse"):
        Design.from_toml("L1 = = 0.08")
    with pytest.raises(InvalidDesignError, match="not found"):
        Design.load(tmp_path / "missing.toml")


def test_the_task_grid_spans_the_cone_and_the_self_rotations():
    from nhh_pin.kinematics import task_grid

    w = Design().workspace
    psi, theta, phi = task_grid(w, 8, 4, 3)
    assert psi.shape == theta.shape == phi.shape == (3, 4, 8)  # (phi, theta, psi)
    np.testing.assert_allclose(psi[0, 0], np.arange(8) * 2 * np.pi / 8)  # [0, 2 pi), the end excluded
    np.testing.assert_allclose(theta[0, :, 0], np.linspace(0.0, w.cone_half_angle, 4))  # both ends
    np.testing.assert_allclose(phi[:, 0, 0], [-w.self_rotation_max, 0.0, w.self_rotation_max])
    assert np.all(psi[1] == psi[0]) and np.all(theta[2] == theta[0]) and np.all(phi[:, 3] == phi[:, 0])
    assert task_grid(w)[0].shape == (5, 6, 36)  # the defaults


def test_the_reach_report_says_where_which_legs_cannot_close():
    import dataclasses

    from nhh_pin.kinematics import task_grid, tree_solution, workspace_reach_report

    assert workspace_reach_report(Design().geometry, Design().workspace) == ""
    # Design refuses it on construction: the geometry of a too-short design, built directly
    geometry = dataclasses.replace(Design().geometry, L1=0.060, L2=0.060)
    workspace = Design().workspace
    report = workspace_reach_report(geometry, workspace)
    psi, theta, phi = task_grid(workspace, 36, 6, 9)
    sol = tree_solution(geometry, psi, theta, phi)
    bad_poses = ~sol.valid
    assert 0 < bad_poses.sum() < bad_poses.size
    first = tuple(np.argwhere(bad_poses)[0])
    d = sol.legs.distance[first]
    lo, hi = abs(geometry.L1 - geometry.L2), geometry.L1 + geometry.L2
    legs = [k + 1 for k in range(3) if not lo <= d[k] <= hi]
    expected = (f"at psi={np.degrees(psi[first]):.1f} deg, theta={np.degrees(theta[first]):.1f} deg, "
                f"phi={np.degrees(phi[first]):.1f} deg leg(s) {legs} cannot close (|C-A| = "
                f"{np.round(d * 1000, 1).tolist()} mm, reach [{lo * 1000:.1f}, {hi * 1000:.1f}] mm); "
                f"{int(bad_poses.sum())} of {bad_poses.size} sampled poses fail")
    assert report == expected
