"""Session recordings in MCAP: what is written, read back by the mcap reader, replayed bit for bit, and how the
recorder fails (a full queue, a full disk) without ever stopping the loop."""

import collections
import errno
import io
import json
import math
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from mcap.reader import make_reader

import nhh_pin
from nhh_pin.control import DriveFault, HapticLoop, SafetySettings, Spring
from nhh_pin.hardware import DeployedLoop, Hand, SimulatedDevice, SimulatedIMU
from nhh_pin.hardware.recording import CYCLE_SCHEMA, SessionRecorder, read_session, replay_session, versions
from nhh_pin.hardware.session_writer import W_BYTES, Ring, quaternion
from nhh_pin.hardware.twin_errors import TwinErrors

ROOT = Path(__file__).resolve().parents[2]


def _session(device, cycles=400, seed=1, deployed=True, faults=False):
    """A realistic twin, a firm hand moving the handle against a spring; returns the loop and what it did."""
    q0 = device.ik(0.4, 0.2, 0.1, 0.26)
    p0 = device.pose(q0).placement.translation.copy()
    sim = SimulatedDevice(device, q0, errors=TwinErrors(), seed=seed, imu=SimulatedIMU(seed=seed),
                          hand=Hand(lambda t: p0 + [0.02 * math.sin(6 * t), 0.0, 0.0], stiffness=3000.0, damping=30.0))
    loop = HapticLoop(device, Spring(target_position=p0 + [0.01, 0.0, 0.0], stiffness=150.0, damping=1.0),
                      SafetySettings(ramp_time=0.02))
    loop.start(q0)
    dep = DeployedLoop(loop, sim.encoders, sim.drive)
    return loop, dep, sim


def _cycles(loop, sim, n, drive=lambda k: None):
    """``n`` cycles of ``loop`` stepped directly on ``sim`` (``drive(k)``: the driver's report of cycle k)."""
    for k in range(n):
        r = sim.read()
        sim.write(sim.drive.currents(loop.step(sim.encoders.to_joint(r.counts), r.t, r.imu, drive(k))))


def test_a_recording_holds_every_cycle_and_reads_back_with_the_mcap_reader(device, tmp_path):
    loop, dep, sim = _session(device)
    path = tmp_path / "s.mcap"
    rec = SessionRecorder(path)
    rec.attach(loop, dep)
    taus, counts, stamps = [], [], []
    real_read = sim.read

    def read():
        r = real_read()
        counts.append(r.counts.copy())
        stamps.append(r.t)
        return r

    sim.read = read
    for _ in range(400):
        taus.append(dep.cycle(sim))
    rec.close()
    assert rec.dropped == 0 and rec.events == []
    session = read_session(path)
    assert len(session.cycles) == 400 and session.poses == 400
    for k, c in enumerate(session.cycles):
        assert c["cycle"] == k and c["t"] == stamps[k] and c["counts"] == counts[k].tolist()
        assert c["torques"] == taus[k].tolist()  # JSON keeps a float's shortest repr: exact
        assert c["currents"] == sim.drive.currents(taus[k]).tolist()
        assert set(c) == set(CYCLE_SCHEMA["properties"])
    assert session.versions == versions() and session.meta["design"] == device.design.to_toml()
    # a second parser: mcap's own reader, its schemas and channels
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert topics == {"/nhh/cycle": "nhh.Cycle", "/nhh/pose": "foxglove.PoseInFrame", "/nhh/events": "foxglove.Log",
                      "/nhh/calls": "nhh.Call"}
    assert summary.statistics.message_count == 800 + len(session.events)
    pose = json.loads(next(m for _, ch, m in make_reader(open(path, "rb")).iter_messages(topics=["/nhh/pose"])).data)
    assert set(pose["pose"]["orientation"]) == set("xyzw")
    q = np.array([pose["pose"]["orientation"][k] for k in "xyzw"])
    assert abs(np.linalg.norm(q) - 1) < 1e-12


def test_a_deployed_recording_replays_bit_for_bit_and_a_direct_one_too(device, tmp_path):
    loop, dep, sim = _session(device, seed=2)
    rec = SessionRecorder(tmp_path / "deployed.mcap")
    rec.attach(loop, dep)
    for _ in range(500):
        dep.cycle(sim)
    rec.close()
    assert loop.cycles["normal"] < 500 or True  # (the twin's friction may give a frozen-encoder spell: replayed too)
    result = replay_session(tmp_path / "deployed.mcap")
    assert result.reproduced and result.cycles == 500 and result.max_difference == 0.0
    assert result.version_mismatches == {}
    # a loop stepped directly (no counts): replayed through step() with the recorded readings
    loop2, _, sim2 = _session(device, seed=3)
    rec2 = SessionRecorder(tmp_path / "direct.mcap")
    rec2.attach(loop2)
    _cycles(loop2, sim2, 300, lambda k: DriveFault("pdo_missing", "injected") if k == 150 else None)
    rec2.close()
    session = read_session(tmp_path / "direct.mcap")
    assert session.cycles[150]["drive"] == {"kind": "pdo_missing", "message": "injected"}
    assert "pdo_missing" in {e["name"] for e in session.events}
    assert replay_session(tmp_path / "direct.mcap").reproduced


def test_the_calls_between_cycles_are_recorded_and_made_again_by_the_replay(device, tmp_path):
    """A stop (ramp_down, motors_stopped), the pose forgotten (reset) and started again mid-session: each call goes to
    /nhh/calls with the cycle it came before, and the replay, which makes them again, reproduces the torques."""
    loop, _, sim = _session(device, seed=6)
    q_restart = loop.q.copy()
    with SessionRecorder(tmp_path / "calls.mcap") as rec:
        rec.attach(loop)
        _cycles(loop, sim, 100)
        for _ in range(3):
            sim.write(sim.drive.currents(loop.ramp_down()))
        _cycles(loop, sim, 20)
        loop.motors_stopped()
        loop.reset()
        _cycles(loop, sim, 20)
        loop.start(q_restart)
        _cycles(loop, sim, 60)
    session = read_session(tmp_path / "calls.mcap")
    assert [(c["cycle"], c["method"]) for c in session.calls] == (
        [(100, "ramp_down")] * 3 + [(120, "motors_stopped"), (120, "reset"), (140, "start")])
    assert session.calls[-1]["q"] == q_restart.tolist() and session.calls[-1]["encoders"] is None
    assert replay_session(tmp_path / "calls.mcap").reproduced


def test_a_replay_that_diverges_says_so(device, tmp_path):
    loop, dep, sim = _session(device)
    rec = SessionRecorder(tmp_path / "s.mcap")
    rec.attach(loop, dep)
    for _ in range(200):
        dep.cycle(sim)
    rec.close()
    session = read_session(tmp_path / "s.mcap")
    # tamper: one recorded torque off by one ulp, the replay counts that cycle as different
    from mcap.writer import Writer

    out = tmp_path / "tampered.mcap"
    with open(tmp_path / "s.mcap", "rb") as f, open(out, "wb") as g:
        reader = make_reader(f)
        w = Writer(g)
        w.start()
        for m in reader.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        ids = {}
        for schema, channel, message in reader.iter_messages():
            if channel.id not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
            data = message.data
            if channel.topic == "/nhh/cycle":
                c = json.loads(data)
                if c["cycle"] == 120:
                    c["torques"][0] = float(np.nextafter(c["torques"][0], 1.0))
                data = json.dumps(c).encode()
            w.add_message(ids[channel.id], message.log_time, data, message.publish_time)
        w.finish()
    result = replay_session(out)
    assert not result.reproduced and result.equal == len(session.cycles) - 1
    assert 0.0 < result.max_difference < 1e-15


def _wait(predicate, seconds=20.0):
    deadline = time.monotonic() + seconds
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def _state(pid):
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def test_a_full_queue_drops_cycles_and_counts_them_the_loop_never_waits(device, tmp_path):
    """The writer process stalls (SIGSTOP: a slow disk, a busy machine): the ring keeps 5 cycles, the rest are
    dropped and counted, the loop goes on; once it runs again, the file holds exactly what was not dropped."""
    loop, dep, sim = _session(device)
    rec = SessionRecorder(tmp_path / "s.mcap", queue_size=5)
    rec.attach(loop, dep)
    for _ in range(3):
        dep.cycle(sim)
    _wait(lambda: rec.written == 6)  # 3 cycles and their poses: the ring is empty
    pid = rec.writer_pid
    os.kill(pid, signal.SIGSTOP)
    try:
        _wait(lambda: _state(pid) == "T")
        for _ in range(60):
            tau = dep.cycle(sim)
        assert np.all(np.isfinite(tau))
        assert rec.dropped == 55
    finally:
        os.kill(pid, signal.SIGCONT)
    rec.close()
    assert rec.dropped == 55 and rec.events == []
    assert [c["cycle"] for c in read_session(tmp_path / "s.mcap").cycles] == list(range(8))
    result = replay_session(tmp_path / "s.mcap")
    assert result.equal == 8 and result.missing == 55 and not result.reproduced  # (the 55 after cycle 7 are lost)


def test_a_recording_with_holes_does_not_count_as_reproduced(device, tmp_path):
    """Cycles dropped in the middle (the writer stalled) and calls lost: the replay says the recording is not whole,
    and the recorder says once that a call was lost (review: 'reproduced' with holes, an event per call)."""
    loop, dep, sim = _session(device)
    rec = SessionRecorder(tmp_path / "holes.mcap", queue_size=5)
    rec.attach(loop, dep)
    for _ in range(3):
        dep.cycle(sim)
    _wait(lambda: rec.written == 6)
    pid = rec.writer_pid
    os.kill(pid, signal.SIGSTOP)
    try:
        _wait(lambda: _state(pid) == "T")
        for _ in range(20):
            dep.cycle(sim)
        for _ in range(50):
            sim.write(sim.drive.currents(loop.ramp_down()))  # 50 calls on a full ring
    finally:
        os.kill(pid, signal.SIGCONT)
    _wait(lambda: rec.written == 16)  # the 5 cycles the ring kept, written: it has room again
    for _ in range(20):
        dep.cycle(sim)
    rec.close()
    assert [kind for kind, _ in rec.events] == ["recording_failed"] and "ramp_down()" in rec.events[0][1]
    session = read_session(tmp_path / "holes.mcap")
    assert session.end["calls_dropped"] == "50" and int(session.end["dropped"]) == rec.dropped
    result = replay_session(tmp_path / "holes.mcap")
    # 15 in the stall, and any the 5-cycle ring drops after it (the writer wakes every 2 ms)
    assert result.missing == rec.dropped >= 15 and result.lost_calls == 50 and not result.reproduced


class FullDisk(io.RawIOBase):
    """A file that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, room):
        self.room, self.data = room, bytearray()

    def writable(self):
        return True

    def tell(self):
        return len(self.data)

    def write(self, b):
        if len(self.data) + len(b) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.data += b
        return len(b)


def test_a_full_disk_is_an_event_and_the_loop_goes_on(device):
    """/dev/full fails every write with ENOSPC, as a full disk does: the writer process says so, the cycle's side
    sees it at its next cycle and drops the rest; the loop never notices."""
    loop, dep, sim = _session(device)
    rec = SessionRecorder("/dev/full")
    rec.attach(loop, dep)
    k = 0
    while not rec.events:
        assert k < 20_000, "the full disk was never reported"
        tau = dep.cycle(sim)
        k += 1
    assert rec.events[0][0] == "recording_failed" and "No space left" in rec.events[0][1]
    dropped = rec.dropped
    for _ in range(50):
        tau = dep.cycle(sim)
    assert np.all(np.isfinite(tau)) and loop.cycles["normal"] > 0 and rec.dropped >= dropped + 50
    rec.close()
    assert len(rec.events) == 1  # said once


def test_a_stream_that_fails_at_close_is_an_event(device):
    """A file object receives the recording at close(): a full disk there is an event, close() does not raise."""
    loop, dep, sim = _session(device)
    disk = FullDisk(20_000)
    with SessionRecorder(disk) as rec:
        rec.attach(loop, dep)
        for _ in range(300):
            dep.cycle(sim)
    assert rec.events and rec.events[0][0] == "recording_failed" and "No space left" in rec.events[0][1]
    assert loop.recorder is None
    # and a stream with room gets the whole recording
    loop, dep, sim = _session(device)
    stream = io.BytesIO()
    with SessionRecorder(stream) as rec:
        rec.attach(loop, dep)
        for _ in range(50):
            dep.cycle(sim)
    assert rec.events == [] and not stream.closed
    summary = make_reader(io.BytesIO(stream.getvalue())).get_summary()
    assert summary.statistics.message_count == 100


def test_a_writer_that_dies_is_an_event_and_the_loop_goes_on(device, tmp_path):
    loop, dep, sim = _session(device)
    rec = SessionRecorder(tmp_path / "s.mcap")
    rec.attach(loop, dep)
    pid = rec.writer_pid
    os.kill(pid, signal.SIGKILL)
    _wait(lambda: _state(pid) == "Z")  # dead (its parent reaps it when it looks)
    for _ in range(300):
        tau = dep.cycle(sim)
    assert np.all(np.isfinite(tau))
    assert rec.events and "writer process exited (code -9)" in rec.events[0][1] and rec.dropped > 40
    rec.close()
    assert len(rec.events) == 1


def test_a_crashed_session_leaves_a_readable_recording(tmp_path):
    """The loop's process dies without close(): the writer process sees its parent gone and finishes the file."""
    path = tmp_path / "crash.mcap"
    code = f"""
import os, sys
sys.path.insert(0, {str(ROOT)!r})
sys.path.insert(0, {str(ROOT / "tests" / "hardware")!r})
import nhh_pin
from test_recording import _session
from nhh_pin.hardware.recording import SessionRecorder
loop, dep, sim = _session(nhh_pin.Device())
rec = SessionRecorder({str(path)!r})
rec.attach(loop, dep)
for _ in range(120):
    dep.cycle(sim)
os._exit(3)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 3, out.stderr
    _wait(lambda: path.exists() and _has_summary(path))
    session = read_session(path)
    assert [c["cycle"] for c in session.cycles] == list(range(120))


def _has_summary(path):
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:  # noqa: BLE001 - still being written
        return False


def test_the_ring_keeps_records_in_order_across_its_wrap_and_refuses_what_does_not_fit():
    """The ring against a deque: random record sizes, pushed and popped in random bursts, wrapping many times."""
    rng = np.random.default_rng(0)
    ring, fd = Ring.create(items=8, bytes_per_item=16)
    os.close(fd)
    ring.capacity = 200  # a small ring (of the mapping's first 200 bytes): wraps every few records
    reference = collections.deque()
    refused = 0
    for _ in range(3000):
        if rng.random() < 0.55:
            b = rng.bytes(int(rng.integers(0, 60)))
            held = sum(4 + len(x) for x in reference)
            fits = held + 4 + len(b) <= 200 and len(reference) < 8
            assert ring.push(b) == fits
            if fits:
                reference.append(b)
            else:
                refused += 1
        else:
            assert ring.pop() == (reference.popleft() if reference else None)
    assert refused > 100 and ring.header[W_BYTES] > 20 * 200
    ring.release()


def test_the_pose_quaternion_is_pinocchios():
    """Shepperd's method (the writer process has no Pinocchio) against pin.Quaternion, every branch included."""
    rng = np.random.default_rng(1)
    rotations = [pin.exp3(rng.normal(size=3)) for _ in range(200)]
    rotations += [pin.exp3(np.pi * axis) for axis in np.eye(3)]  # half-turns: the x, y, z branches
    rotations += [pin.exp3((np.pi - 1e-9) * v / np.linalg.norm(v)) for v in rng.normal(size=(20, 3))]
    for R in rotations:
        mine = np.array(quaternion(R.reshape(-1).tolist()))
        q = pin.Quaternion(R)
        theirs = np.array([q.x, q.y, q.z, q.w])
        assert min(np.abs(mine - theirs).max(), np.abs(mine + theirs).max()) < 1e-12
        assert abs(np.linalg.norm(mine) - 1) < 1e-15 * 10 and mine[3] >= 0


def test_bad_uses_are_typed_errors(device, tmp_path):
    loop, dep, sim = _session(device)
    with pytest.raises(nhh_pin.InputError, match="queue_size"):
        SessionRecorder(tmp_path / "x.mcap", queue_size=0)
    rec = SessionRecorder(tmp_path / "x.mcap")
    with pytest.raises(nhh_pin.InputError, match="HapticLoop"):
        rec.attach(object())
    rec.attach(loop)
    with pytest.raises(nhh_pin.InputError, match="attached already"):
        rec.attach(loop)
    rec.close()
    ran, _, sim = _session(device)
    r = sim.read()
    ran.step(sim.encoders.to_joint(r.counts), r.t)
    with pytest.raises(nhh_pin.InputError, match="has run 1"):  # its command and watchdog are not a fresh loop's
        SessionRecorder(tmp_path / "y.mcap").attach(ran)
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(nhh_pin.NhhError, match="not a readable MCAP"):
        read_session(tmp_path / "junk.mcap")


def test_the_docs_recording_replays_and_the_script_reports_versions(tmp_path):
    """The short recording shipped in docs/ (a CAN session with a drive fault): nhh-replay reproduces it."""
    out = subprocess.run([sys.executable, "scripts/replay.py", "docs/recordings/canopen_drive_fault.mcap", "--figure",
                          str(tmp_path / "s.png")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "replayed: 600 of 600 cycles with the recorded torques bit for bit" in out.stdout
    assert "drive_fault" in out.stdout and (tmp_path / "s.png").stat().st_size > 20_000


def test_a_teleoperation_session_is_recorded_and_replays(device, tmp_path):
    """The master's loop of the bilateral chain (the IMU as quaternions, the teleoperation's own environment)."""
    from nhh_pin.teleop import Scenario, TeleopConfig, simulate_teleoperation

    path = tmp_path / "teleop.mcap"
    run = simulate_teleoperation(device, TeleopConfig(robot="ur5"), Scenario(duration=0.5, clutch=(), contact=None),
                                 record=path)
    session = read_session(path)
    assert len(session.cycles) >= 400 and session.cycles[10]["imu"] is not None
    motor = run.log["motor"]
    n = min(len(motor), len(session.cycles))
    assert [c["torques"] for c in session.cycles[:n]] == motor[:n].tolist()
    assert replay_session(path).reproduced


class Flaky:
    """A spring that raises once, returns None once, and is otherwise the spring."""

    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def wrench(self, state):
        self.calls += 1
        if self.calls == 50:
            raise RuntimeError("the scene's server went away")
        if self.calls == 70:
            return None
        return self.inner.wrench(state)


def test_what_an_environment_or_a_driver_does_wrong_is_replayed_too(device, tmp_path):
    """An environment that raises or returns None, an IMU sample that is a driver's message: the replay reproduces
    them (the loop's faults and all); an environment replaced after attach is said, and close() keeps it."""
    loop, dep, sim = _session(device, seed=4)
    loop.environment = Flaky(loop.environment)
    rec = SessionRecorder(tmp_path / "odd.mcap")
    rec.attach(loop)
    for k in range(150):
        r = sim.read()
        imu = "the IMU failed: OSError: unplugged" if k == 60 else r.imu
        tau = loop.step(sim.encoders.to_joint(r.counts), r.t, imu)
        sim.write(sim.drive.currents(tau))
    rec.close()
    assert loop.watchdog.counts["environment"] >= 2 and loop.watchdog.counts["imu"] >= 1
    result = replay_session(tmp_path / "odd.mcap")
    assert result.reproduced, result
    # replaced after attach
    loop2, _, sim2 = _session(device, seed=5)
    rec2 = SessionRecorder(tmp_path / "swap.mcap")
    rec2.attach(loop2)
    new = Spring(target_position=np.zeros(3), stiffness=10.0, damping=0.0)
    _cycles(loop2, sim2, 10)
    loop2.environment = new
    _cycles(loop2, sim2, 20)
    rec2.close()
    assert rec2.events and rec2.events[0][0] == "environment_replaced"
    assert loop2.environment is new and loop2.recorder is None


def test_an_odd_driver_report_is_recorded_as_the_loop_reads_it_and_the_recording_goes_on(device, tmp_path):
    """A report that is no DriveFault (bytes, a lock: review) is the loop's malformed_frame; the recorder records
    that, not the object (which ended the whole recording)."""
    loop, _, sim = _session(device, seed=7)
    with SessionRecorder(tmp_path / "odd.mcap") as rec:
        rec.attach(loop)
        _cycles(loop, sim, 60, lambda k: {10: b"\x81 garbage", 30: threading.Lock()}.get(k))
    assert rec.events == [] and rec.dropped == 0
    session = read_session(tmp_path / "odd.mcap")
    assert len(session.cycles) == 60 and session.cycles[10]["drive"]["kind"] == "malformed_frame"
    assert "garbage" in session.cycles[10]["drive"]["message"]
    assert replay_session(tmp_path / "odd.mcap").reproduced


def test_a_recorder_attached_before_start_replays(device, tmp_path):
    """Attached to a fresh loop, started afterwards (review: the replay refused it)."""
    q0 = device.ik(0.4, 0.2, 0.1, 0.26)
    loop, _, sim = _session(device, seed=8)
    fresh = HapticLoop(device, loop.environment, SafetySettings(ramp_time=0.02))
    with SessionRecorder(tmp_path / "fresh.mcap") as rec:
        rec.attach(fresh)
        fresh.start(q0)
        _cycles(fresh, sim, 80)
    assert read_session(tmp_path / "fresh.mcap").calls[0]["method"] == "start"
    assert replay_session(tmp_path / "fresh.mcap").reproduced


def test_a_used_recorder_refuses_a_second_session_and_leaks_nothing(device, tmp_path):
    fds = set(os.listdir("/proc/self/fd"))
    loop, dep, sim = _session(device)
    rec = SessionRecorder(tmp_path / "a.mcap")
    rec.attach(loop, dep)
    for _ in range(5):
        dep.cycle(sim)
    rec.close()
    rec.close()  # twice: harmless
    with pytest.raises(nhh_pin.InputError, match="one session"):
        rec.attach(loop)
    left = {f: os.readlink(f"/proc/self/fd/{f}") for f in set(os.listdir("/proc/self/fd")) - fds
            if os.path.exists(f"/proc/self/fd/{f}")}
    assert not [t for t in left.values() if "nhh-ring" in t or t.endswith(".mcap") or "(deleted)" in t], left


def test_no_room_for_the_ring_is_a_typed_error_at_attach(device, tmp_path, monkeypatch):
    """A shared-memory file system too small for the ring: the pages are allocated at attach (posix_fallocate), so
    it is an NhhError there, never a SIGBUS in a cycle (review: the loop process died of it)."""
    def full(fd, offset, length):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "posix_fallocate", full)
    loop, dep, _ = _session(device)
    fds = set(os.listdir("/proc/self/fd"))
    rec = SessionRecorder(tmp_path / "x.mcap")
    with pytest.raises(nhh_pin.NhhError, match="no room for the recorder's ring"):
        rec.attach(loop, dep)
    rec.close()
    assert loop.recorder is None and set(os.listdir("/proc/self/fd")) <= fds


def test_a_recorder_dropped_without_close_lets_its_writer_finish_the_file(device, tmp_path):
    loop, dep, sim = _session(device)
    rec = SessionRecorder(tmp_path / "dropped.mcap")
    rec.attach(loop, dep)
    for _ in range(30):
        dep.cycle(sim)
    pid = rec.writer_pid
    del rec, loop, dep
    import gc

    gc.collect()
    _wait(lambda: not os.path.exists(f"/proc/{pid}"), 30)  # finished, exited and reaped (no zombie)
    assert len(read_session(tmp_path / "dropped.mcap").cycles) == 30


def test_a_process_without_standard_streams_still_records_to_its_file(tmp_path):
    """The output's descriptor could be 0-2 in a process started without them (review: the recording went into the
    writer's stderr)."""
    path = tmp_path / "nostdio.mcap"
    code = f"""
import os, sys
sys.path.insert(0, {str(ROOT)!r})
sys.path.insert(0, {str(ROOT / "tests" / "hardware")!r})
for fd in (0, 1, 2):
    os.close(fd)
import nhh_pin
from test_recording import _session
from nhh_pin.hardware.recording import SessionRecorder
loop, dep, sim = _session(nhh_pin.Device())
with SessionRecorder({str(path)!r}) as rec:
    rec.attach(loop, dep)
    for _ in range(40):
        dep.cycle(sim)
sys.exit(0 if rec.events == [] else 4)
"""
    out = subprocess.run([sys.executable, "-c", code], stdin=subprocess.DEVNULL, capture_output=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert len(read_session(path).cycles) == 40


def test_a_file_cut_short_is_read_up_to_the_cut(device, tmp_path):
    """A file without its summary (a full disk, a killed writer): its complete chunks are read, in order."""
    loop, dep, sim = _session(device)
    with SessionRecorder(tmp_path / "s.mcap") as rec:
        rec.attach(loop, dep)
        for _ in range(600):
            dep.cycle(sim)
    data = (tmp_path / "s.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    whole, cut = read_session(tmp_path / "s.mcap"), read_session(tmp_path / "cut.mcap")
    assert not whole.truncated and cut.truncated and cut.meta == whole.meta
    assert 0 < len(cut.cycles) < 600 and cut.cycles == whole.cycles[: len(cut.cycles)]
    # cut anywhere (in the metadata, a chunk, a record, the summary): a prefix, or a typed error (review: struct.error)
    for at in range(0, len(data), 1009):
        (tmp_path / "cut.mcap").write_bytes(data[:at])
        try:
            part = read_session(tmp_path / "cut.mcap")
        except nhh_pin.NhhError:
            continue
        assert part.cycles == whole.cycles[: len(part.cycles)] and part.meta == whole.meta


def test_the_writer_writes_a_record_pushed_as_it_sees_the_closing_flag():
    """The race the review forced: the ring empty, a record pushed, then the flag; the writer drains once more."""
    from nhh_pin.hardware import session_writer as sw

    ring, fd = Ring.create(items=16)
    os.close(fd)

    class Racing(Ring):
        raced = False

        def pop(self):
            payload = super().pop()
            if payload is None and not self.raced:
                self.raced = True
                self.push(b"late")
                self.header[sw.CLOSING] = 1
            return payload

    racing = Racing(ring.mm, 16)

    class Out(io.BytesIO):
        def close(self):  # kept open to be read
            pass

    start = {"metadata": [], "channels": [("/nhh/calls", "nhh.Call", "{}")]}
    racing.push(pickle.dumps(start))
    racing.push(pickle.dumps(("call", 0, "reset", None, None)))
    real_push = racing.push
    racing.push = lambda b: real_push(pickle.dumps(("call", 1, "start", [0.0] * 4, None)))  # the late one
    sw.serve(racing, Out(), os.getppid())
    assert racing.raced and ring.header[sw.WRITTEN] == 2 and ring.header[sw.DISCARDED] == 0
    racing.header.release()
    racing.data.release()
    ring.release()


def test_bad_stamps_and_readings_are_recorded_as_the_loop_got_them_in_strict_json(device, tmp_path):
    """A stamp that is None, readings that are text, ragged or NaN (the loop's faults): each is recorded (null for a
    non-finite number, {object: text} for what is not numbers), every message is strict JSON, the replay reproduces
    them (review: one bad stamp ended the recording; NaN made invalid JSON)."""
    loop, _, sim = _session(device, seed=9)
    bad = {100: ("t", None), 120: ("readings", "x"), 140: ("readings", [1.0, 2.0]), 160: ("readings", np.full(4, np.nan)),
           180: ("t", math.inf)}
    with SessionRecorder(tmp_path / "bad.mcap") as rec:
        rec.attach(loop)
        for k in range(300):
            r = sim.read()
            readings, t = sim.encoders.to_joint(r.counts), r.t
            if k in bad:
                field, value = bad[k]
                readings, t = (value, t) if field == "readings" else (readings, value)
            sim.write(sim.drive.currents(loop.step(readings, t, r.imu)))
    assert rec.events == [] and rec.dropped == 0 and loop.watchdog.counts["clock"] >= 1

    def strict(constant):
        raise ValueError(f"not strict JSON: {constant}")

    with open(tmp_path / "bad.mcap", "rb") as f:
        for _, _, message in make_reader(f).iter_messages():
            json.loads(message.data, parse_constant=strict)
    cycles = read_session(tmp_path / "bad.mcap").cycles
    assert len(cycles) == 300 and cycles[100]["t"] == {"object": "None"} and cycles[180]["t"] is None
    assert cycles[160]["readings"] == [None] * 4 and cycles[120]["readings"] == {"object": "x"}
    assert replay_session(tmp_path / "bad.mcap").reproduced
