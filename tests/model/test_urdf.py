from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from nhh_pin import Design, generate_urdf
from nhh_pin.model.urdf import NAMED_FRAMES, joint_limits
from nhh_pin.resources import urdf_path


def test_committed_urdf_is_the_generated_one():
    committed = urdf_path().read_text()
    assert committed == generate_urdf(Design.paper()), (
        "nhh_pin/data/nhh.urdf (robots/nhh.urdf) is out of date: run `python scripts/make_urdf.py`")
    repo_copy = Path(__file__).resolve().parents[2] / "robots" / "nhh.urdf"
    if repo_copy.exists():  # a source checkout: the repository's path is the same file
        assert repo_copy.read_text() == committed


def test_joints_are_revolute_or_prismatic_with_limits(device):
    m = device.model
    assert m.nq == m.nv == 14
    for j in range(1, m.njoints):
        assert m.joints[j].shortname() in ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelPZ")
    assert np.all(np.isfinite(m.lowerPositionLimit)) and np.all(m.lowerPositionLimit < m.upperPositionLimit)


def test_named_frames_exist(device):
    for name in NAMED_FRAMES:
        assert device.model.existFrame(name), name


def test_inertias_are_physical(device):
    for inertia in device.model.inertias[1:]:
        assert inertia.mass > 0
        eig = np.linalg.eigvalsh(inertia.inertia)
        assert np.all(eig > 0)
        a, b, c = sorted(eig)
        assert a + b >= c * (1 - 1e-12)  # triangle inequality of principal moments


def test_total_mass_matches_the_primitives():
    d = Design()
    m = pin.buildModelFromXML(generate_urdf(d))
    total = sum(i.mass for i in m.inertias[1:])
    # independent hand count of the biggest pieces: six aluminium bars, handle, motor
    bars = 3 * d.density * (d.L1 + d.L2) * d.link_width * d.link_thickness
    assert total > bars + d.handle_mass + d.translation_motor_mass
    assert total < 2.0  # kg: a plausible desktop haptic device


def _yourdfpy_placements(urdf, model, q):
    cfg = {}
    for j in range(1, model.njoints):
        cfg[model.names[j]] = float(q[model.joints[j].idx_q])
    urdf.update_cfg(cfg)
    return {name: urdf.get_transform(name, "base") for name in urdf.link_map}


@pytest.mark.parametrize("assembled", [True, False])
def test_yourdfpy_and_pinocchio_agree(device, rng, assembled, tmp_path):
    path = tmp_path / "nhh.urdf"
    path.write_text(device.urdf)
    urdf = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    m, d = device.model, device.model.createData()
    worst = 0.0
    for _ in range(10):
        if assembled:
            q = device.ik(*device.random_pose(rng))
        else:
            q = rng.uniform(m.lowerPositionLimit, m.upperPositionLimit)
        pin.forwardKinematics(m, d, q)
        pin.updateFramePlacements(m, d)
        ref = _yourdfpy_placements(urdf, m, q)
        for name, T in ref.items():
            fid = m.getFrameId(name, pin.BODY)
            worst = max(worst, np.abs(d.oMf[fid].homogeneous - T).max())
    assert worst < 1e-12


def test_limits_cover_the_task_workspace():
    d = Design()
    lim = joint_limits(d)
    assert lim["translation"] == d.stroke_range
    lo, hi = lim["slide"]
    assert lo <= d.H <= d.H / np.cos(d.cone_half_angle) <= hi


def test_the_slider_is_one_bored_part_counted_once():
    """The slider (on the platform's U-joint) and its seat (on the passive slide) are the outer shell
    and the inner sleeve of one bored part around the shaft: together they weigh the tube's mass."""
    import math

    d = Design()
    m = pin.buildModelFromXML(generate_urdf(d))
    masses = {m.names[j]: m.inertias[j].mass for j in range(1, m.njoints)}
    tube = d.density * math.pi * (d.slider_radius**2 - d.shaft_radius**2) * d.slider_length
    assert masses["platform_uy"] + masses["slide"] == pytest.approx(tube, rel=1e-12)
    assert tube == pytest.approx(0.0641, abs=1e-4)  # kg: 2700 kg/m^3, 30 mm outer, 12 mm bore, 40 mm long
