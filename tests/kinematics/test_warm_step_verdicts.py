"""The warm step's verdicts on real readings: a translation beyond its stroke is refused as
"limits" (the closures would close), an exact step is "ok", and the determinant it reports is the
kernel's at the configuration it returns."""

import math

import numpy as np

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
