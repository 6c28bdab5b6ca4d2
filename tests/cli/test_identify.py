"""nhh-identify end to end (slow: it starts processes): on the twin, and from saved logs."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

import nhh_pin as nh
from nhh_pin.hardware import TwinErrors
from nhh_pin.hardware.payload import Payload
from nhh_pin.identification import ClosedChainRegressor, base_parameters
from nhh_pin.identification.log_file import load_log, save_log
from nhh_pin.identification.payload import payload_device
from nhh_pin.identification.static import StaticLog, frozen_friction_from, static_plan
from nhh_pin.model import IdentifiedModel

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def identify(*args):
    return subprocess.run([sys.executable, "scripts/identify.py", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)


def plant_logs(folder, seed=2, n=10):
    """Logs of what the controller would command to hold twin ``seed``'s bodies (Pinocchio's gravity), saved."""
    device = nh.load()
    draw = TwinErrors().draw(device, seed)
    reg = ClosedChainRegressor(device)
    P = reg.parameters_of(draw.plant_model(device))
    plant = nh.Device(device.design, IdentifiedModel(device.design.design_vector, P.inertial, P.armature,
                                                     np.zeros(14), np.zeros(14), np.ones(14), np.ones(4), np.zeros(4)))
    plan = static_plan(device, n, seed=5)
    rng = np.random.default_rng(0)
    for payload, name in ((None, "static_log.npz"), (Payload(2.0), "static_payload_log.npz")):
        holder = plant if payload is None else payload_device(plant, payload)
        tau = np.array([holder.gravity_motor_torques(q) for q in plan.configurations]) / draw.torque_constant_factor
        tau2 = np.repeat(tau[:, None], 2, axis=1) + 1e-6 * rng.normal(size=(n, 2, 4))
        qa = np.array([device.actuated(q) for q in plan.configurations])
        save_log(StaticLog(device.design.design_vector, plan.poses, np.repeat(qa[:, None], 2, axis=1), tau2,
                           np.full((n, 2, 4), 1e-6), np.zeros((n, 2)), plan.window, payload=payload), folder / name)
    return reg, plant, draw.torque_constant_factor


def test_saved_logs_give_the_plants_model_and_a_log_with_a_nan_is_refused(tmp_path):
    reg, plant, factor = plant_logs(tmp_path)
    out = identify("--logs", str(tmp_path), "--out", str(tmp_path / "fit"))
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("the paper design: 10 poses")
    assert sum(1 for ln in lines if "torque-constant factor, motor" in ln) == 4
    summary = json.loads((tmp_path / "fit" / "identify.json").read_text())
    assert "beta_twin" not in summary  # no truth without the twin
    # the file Device loads carries the fitted base parameters exactly, and they are the plant's
    device = nh.load(identified=tmp_path / "fit" / "nhh.identified.toml")
    base = base_parameters(reg, "gravity")
    beta = base.of(reg.parameters_of(device.model).vector())
    np.testing.assert_allclose(beta, summary["beta"], rtol=0, atol=1e-9)
    beta_plant = base.of(reg.parameters_of(plant.model).vector())
    np.testing.assert_allclose(beta, beta_plant, rtol=0, atol=1e-3 * np.abs(beta_plant).max())
    np.testing.assert_allclose(device.identified.torque_constant_factor, factor, rtol=1e-3)
    img = imread(tmp_path / "fit" / "identify_torques.png")[..., :3]
    assert (img < 0.9).any(axis=-1).mean() > 0.03  # not blank
    log = load_log(tmp_path / "static_log.npz")
    torque = log.torque.copy()
    torque[1, 0, 2] = np.nan
    save_log(StaticLog(log.design_vector, log.poses, log.qa, torque, log.torque_std, log.t, log.window),
             tmp_path / "static_log.npz")
    refused = identify("--logs", str(tmp_path), "--out", str(tmp_path / "fit"))
    assert refused.returncode == 2 and "InputError" in refused.stderr and "non-finite" in refused.stderr
    missing = identify("--logs", str(tmp_path / "nowhere"), "--out", str(tmp_path / "fit"))
    assert missing.returncode == 2 and "not found" in missing.stderr


@pytest.mark.heavy
def test_on_the_twin_with_the_prior_and_without(tmp_path):
    out = identify("--poses", "3", "--seed", "3", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert any(ln.startswith("against the twin: |beta - beta_twin|") for ln in out.stdout.splitlines())
    summary = json.loads((tmp_path / "identify.json").read_text())
    device = nh.load(identified=tmp_path / "nhh.identified.toml")
    assert "twin seed 3" in device.identified.source
    reg = ClosedChainRegressor(device)
    np.testing.assert_allclose(base_parameters(reg, "gravity").of(reg.parameters_of(device.model).vector()),
                               summary["beta"], rtol=0, atol=1e-9)
    for name in ("static_log.npz", "static_payload_log.npz"):
        assert load_log(tmp_path / name).n == 3
    assert load_log(tmp_path / "static_payload_log.npz").payload.mass == 2.0
    # the static friction for the frozen-encoder rule, from the crossings' bands; the CAN session takes it from the log
    friction = frozen_friction_from(load_log(tmp_path / "static_log.npz"), nh.load())
    np.testing.assert_allclose(summary["frozen_friction"], friction, rtol=1e-12)
    assert 2.0 * 1.25 < friction[3] < 7.0 * 1.25 * 1.1  # the shaft's 2-7 N (x the margin; viscous, torque constants)
    assert "static friction at the joints" in out.stdout
    sessions = {}
    for extra in ([], ["--static-log", str(tmp_path / "static_log.npz")]):
        can = subprocess.run([sys.executable, "scripts/canopen_drives.py", "--seed", "3", "--cycles", "1000", "--out",
                              str(tmp_path / "can"), *extra], cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert can.returncode == 0, can.stderr
        sessions[bool(extra)] = json.loads((tmp_path / "can" / "canopen.json").read_text())["statuses"]
    assert f"static friction from {tmp_path / 'static_log.npz'}" in can.stdout
    # the spring pulls the handle along the shaft against a hand that reverses: the shaft's friction holds it still
    # at each reversal, which the rule took for a dead encoder without the friction
    assert sessions[False].get("frozen_encoder", 0) > 100 and sessions[True].get("frozen_encoder", 0) < 20
    # the least squares alone: three poses do not pin the gravity down (a 21 g body's centre of mass moves by
    # metres), and the model is refused rather than written
    alone = identify("--logs", str(tmp_path), "--no-prior", "--out", str(tmp_path / "alone"))
    assert alone.returncode == 2 and "IdentificationError" in alone.stderr and "not plausible" in alone.stderr
    assert not (tmp_path / "alone" / "nhh.identified.toml").exists()
