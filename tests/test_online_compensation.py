"""The runtime's causal compensation pipeline (OnlineCompensator) against the batch one (issue 9).

Fed the same MRU samples with the same tracker jerk levels, the online nodes must equal the batch
pipeline's references at the same times: an independent check, since the batch pipeline is vectorised
over the whole record (scipy lfilter, the numba tracker) and the online one runs one sample at a time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from helideck.control.compensation import (FLAG_STALE, CompensationSpec, OnlineCompensator,
                                           compensation_reference)
from helideck.errors import ParameterError
from helideck.kinematics.exact import ExactKinematics
from helideck.params.presets import load_preset

KIN = ExactKinematics(load_preset("prototype"))
JERK = (0.02, 0.02, 0.005, 0.05)


def _mru(n=400, fs=50.0, seed=3, invalid=(120, 123)):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    w = 2 * math.pi / 4.0
    y = np.column_stack([math.radians(4) * np.sin(w * t), math.radians(3) * np.sin(0.8 * w * t + 1),
                         0.06 * np.sin(0.9 * w * t + 2), 0.01 * np.sin(0.3 * w * t)])
    y += rng.normal(0, [3e-4, 3e-4, 1e-3, 1e-4], y.shape)
    valid = np.ones(n, bool)
    valid[invalid[0]:invalid[1]] = False
    y[~valid] = np.nan
    return t, y, valid


@pytest.mark.parametrize("heave,lowpass,speed", [(False, 0.0, None), (True, 2.0, None), (True, 0.0, 0.05)])
def test_online_nodes_equal_batch(heave, lowpass, speed):
    mt, y, valid = _mru()
    spec = CompensationSpec(heave=heave, heave_lowpass_hz=lowpass, leg_speed_max_m_s=speed, soft_margin_m=0.01,
                            warn_margin_m=0.01, knee_m=0.01, node_period_s=0.02)
    dt = 1e-3
    t = np.arange(int(7.9 / dt)) * dt
    cr = compensation_reference(KIN, t, mt, y, valid, spec, jerk_std=JERK)
    on = OnlineCompensator(KIN, spec, 50.0, jerk_std=JERK)
    nodes = np.arange(0, t.size, 20)
    k = 0
    Ls, vs = [], []
    for kn in nodes:
        while k < mt.size and mt[k] <= t[kn]:
            on.update(mt[k], *y[k], valid=valid[k])
            k += 1
        L, v, _ = on.node(t[kn])
        Ls.append(L)
        vs.append(v)
    Ls, vs = np.array(Ls), np.array(vs)
    skip = 3  # the batch heave rate is a central difference over the nodes, the online one backward
    assert np.max(np.abs(Ls - cr.ref[nodes, 0])) < 1e-9
    # (the batch's last node is a one-sided difference: left out)
    tol_v = 1e-9 if not heave else 1e-2 * np.max(np.abs(cr.ref[:, 1]))
    # and, with heave, the nodes next to the held samples, where a backward and a central difference
    # of the held (flat, then jumping) heave differ by the jump over one node
    keep = np.ones(nodes.size, bool)
    keep[:skip] = keep[-1] = False
    if heave:
        keep &= np.abs(t[nodes] - 2.43) > 0.15
    dv = np.abs(vs[keep] - cr.ref[nodes[keep], 1])
    if heave:  # typical, not worst (a speed limit switching on is a kink in the heave rate)
        assert np.median(dv) < tol_v
    else:
        assert np.max(dv) < tol_v
    if not heave:  # the legs really move: the comparison is not between two constants
        assert np.ptp(Ls[:, 0]) > 0.01


def test_online_extrapolation_tracks_between_nodes():
    mt, y, valid = _mru(invalid=(0, 0))
    spec = CompensationSpec(heave=False, node_period_s=0.02)
    t = np.arange(7000) * 1e-3
    cr = compensation_reference(KIN, t, mt, y, valid, spec, jerk_std=JERK)
    on = OnlineCompensator(KIN, spec, 50.0, jerk_std=JERK)
    k, err = 0, []
    for j, tj in enumerate(t):
        fed = False
        while k < mt.size and mt[k] <= tj:
            on.update(mt[k], *y[k])
            k += 1
            fed = True
        if fed:
            on.node(tj)
        err.append(on.reference(tj)[0] - cr.ref[j, 0])
    err = np.abs(np.array(err[1000:]))
    # between nodes: linear extrapolation vs cubic Hermite interpolation, O(a dt^2) with dt <= 20 ms
    amax = np.max(np.abs(cr.ref[:, 2]))
    assert err.max() < 0.5 * amax * 0.02 ** 2 + 1e-6


def test_online_estimates_jerk_and_goes_stale():
    mt, y, valid = _mru(invalid=(0, 0))
    spec = CompensationSpec(heave=True)
    on = OnlineCompensator(KIN, spec, 50.0)
    for k in range(mt.size):
        on.update(mt[k], *y[k])
    L, v, f = on.node(mt[-1] + 0.001)
    assert np.all(np.isfinite(L)) and not f & FLAG_STALE
    _, _, f = on.node(mt[-1] + spec.stale_s + spec.latency_s + 0.01)
    assert f & FLAG_STALE
    with pytest.raises(ParameterError, match="jerk_std"):
        OnlineCompensator(KIN, spec, 50.0, jerk_std=(1, 2, 3))
    with pytest.raises(ParameterError, match="MRU samples"):
        OnlineCompensator(KIN, spec, 50.0).node(0.0)


def test_rpy_to_matrix_written_out_equals_the_product_and_scipy():
    """The written-out rpy_to_matrix (runtime speed) against rotx @ roty @ rotz and scipy's intrinsic XYZ."""
    from scipy.spatial.transform import Rotation

    from helideck.kinematics.rotations import rotx, roty, rotz, rpy_to_matrix

    a = np.random.default_rng(5).uniform(-3.0, 3.0, (500, 3))
    R = rpy_to_matrix(a[:, 0], a[:, 1], a[:, 2])
    assert np.abs(R - rotx(a[:, 0]) @ roty(a[:, 1]) @ rotz(a[:, 2])).max() < 1e-14
    assert np.abs(R - Rotation.from_euler("XYZ", a).as_matrix()).max() < 1e-14
    assert rpy_to_matrix(0.1, 0.2).shape == (3, 3)
