"""The warm step's verdicts on real readings: a translation beyond its stroke is refused as
"limits" (the closures would close), an exact step is "ok", and the determinant it reports is the
kernel's at the configuration it returns."""

import math

import numpy as np

import nhh_pin

POSE = (0.3, math.radians(10), 0.0, 0.28)


def test_a_translation_beyond_the_stroke_is_refused_as_limits(device):
    fk, chain = device.kinematics, device.chain
    q = device.ik(*POSE)
    qa = device.actuated(q)
    iT = chain.actuated_q[3]
    for T, status in ((chain.upper[iT] + 1e-3, "limits"), (chain.lower[iT] - 1e-3, "limits"),
                      (chain.upper[iT] - 1e-3, "ok")):
        reading = qa.copy()
        reading[3] = T
        res = fk.warm_checked(reading, q)
        assert res.status == status, (T, res.status)
        if status == "ok":
            assert res.q is not None and res.q[iT] == T
            assert res.determinant == fk.determinant(res.q)
        else:
            assert res.q is None and np.isfinite(res.determinant)


def test_the_compiled_warm_step_that_fk_takes_gives_the_python_verdicts(device, rng):
    """ForwardKinematics.warm_fast (compiled, what solve takes) against warm_checked (its oracle)."""
    fk, chain = device.kinematics, device.chain
    iT = chain.actuated_q[3]
    seen = set()
    for _ in range(200):
        pose = np.array(device.random_pose(rng))
        q = device.ik(*pose)
        try:
            qa = device.actuated(device.ik(*(pose + rng.normal(0.0, [0.05, 0.03, 0.1, 0.003]))))
        except nhh_pin.NhhError:
            continue
        if rng.random() < 0.1:
            qa[3] = chain.upper[iT] + 1e-3  # beyond the stroke: "limits"
        for max_step in (0.3, 0.05):
            ref, got = fk.warm_checked(qa, q, max_step), fk.warm_fast(qa, q, max_step)
            assert got.status == ref.status
            seen.add(got.status)
            assert abs(got.determinant - ref.determinant) <= 1e-12 * abs(ref.determinant)
            if ref.q is not None:
                np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=1e-12)
                np.testing.assert_array_equal(device.fk(qa, q_guess=q), got.q)
    assert {"ok", "no_convergence", "limits"} <= seen
    crossings = 0
    while crossings < 3:  # steps across a parallel singularity (the kernel determinant changes sign)
        pose = np.array(device.random_pose(rng))
        try:
            q, q2 = device.ik(*pose), device.ik(*(pose + rng.normal(0.0, [0.2, 0.05, 0.3, 0.0])))
        except nhh_pin.NhhError:
            continue
        ref = fk.warm_checked(device.actuated(q2), q, max_step=10.0)
        if ref.status != "mode_change":
            continue
        got = fk.warm_fast(device.actuated(q2), q, max_step=10.0)
        assert got.status == "mode_change" and got.q is None
        assert abs(got.determinant - ref.determinant) <= 1e-12 * abs(ref.determinant)
        crossings += 1
