"""The engineer's set-point (issue 10; the thesis's LabVIEW panel): the runtime's checks before a move."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helideck.control.trajectory import unit_profile
from helideck.errors import ParameterError
from helideck.io.runtime import Runtime, runtime_config_from_mapping


@pytest.fixture(scope="module")
def rt():
    return Runtime(runtime_config_from_mapping({"runtime": {"scenario": "lab-prototype"}}))


def test_ranges_are_named_with_their_limits(rt):
    z = rt.z_home
    r = rt.setpoint_ranges
    cases = [
        (dict(alpha_rad=r["alpha_max_rad"] * 1.01, beta_rad=0.0, z_m=z, duration_s=5.0), "alpha_rad"),
        (dict(alpha_rad=0.0, beta_rad=-r["beta_max_rad"] * 1.01, z_m=z, duration_s=5.0), "beta_rad"),
        (dict(alpha_rad=0.0, beta_rad=0.0, z_m=r["z_max_m"] + 1e-3, duration_s=5.0), "z_m"),
        (dict(alpha_rad=0.0, beta_rad=0.0, z_m=z, duration_s=0.1), "duration_s"),
        (dict(alpha_rad=0.0, beta_rad=0.0, z_m=z, duration_s=601.0), "duration_s"),
        (dict(alpha_rad=math.nan, beta_rad=0.0, z_m=z, duration_s=5.0), "alpha_rad"),
        (dict(alpha_rad="0.1", beta_rad=0.0, z_m=z, duration_s=5.0), "alpha_rad"),
        (dict(alpha_rad=True, beta_rad=0.0, z_m=z, duration_s=5.0), "alpha_rad"),
        (dict(alpha_rad=0.0, beta_rad=0.0, z_m=z, duration_s=5.0, gamma_rad=0.1), "setpoint"),
    ]
    for args, name in cases:
        with pytest.raises(ParameterError) as e:
            rt.check_setpoint(**args)
        assert e.value.name == name, (args, e.value)
    with pytest.raises(ParameterError):
        rt.command("SETPOINT", alpha_rad=1.0, beta_rad=0.0, z_m=z, duration_s=5.0)
    assert not rt._queue  # a refused set-point queues nothing
    with pytest.raises(ParameterError, match="alpha_rad = 0.1 is invalid: must be a known field of this command"):
        rt.command("START", alpha_rad=0.1)  # the one command schema: START takes no fields
    for bad in (10 ** 400, True, "0.1", float("nan"), [0.1]):  # finding 3: types checked before any arithmetic
        with pytest.raises(ParameterError, match="alpha_rad"):
            rt.command("SETPOINT", alpha_rad=bad, beta_rad=0.0, z_m=z, duration_s=5.0)
    with pytest.raises(ParameterError, match="alpha_rad"):  # the check itself refuses, never raises
        rt.check_setpoint(alpha_rad=10 ** 400, beta_rad=0.0, z_m=z, duration_s=5.0)
    assert not rt._queue


def test_a_corner_out_of_the_stroke_is_refused(rt):
    # both angles at their limits and the platform low: some leg leaves its stroke
    r = rt.setpoint_ranges
    with pytest.raises(ParameterError) as e:
        rt.check_setpoint(alpha_rad=r["alpha_max_rad"], beta_rad=r["beta_max_rad"], z_m=r["z_min_m"], duration_s=60.0)
    assert e.value.name == "setpoint" and "stroke" in e.value.limit


def test_the_shortest_duration_is_what_the_actuators_allow(rt):
    z = rt.z_home
    a, b = 0.12, -0.08
    with pytest.raises(ParameterError) as e:
        rt.check_setpoint(alpha_rad=a, beta_rad=b, z_m=z, duration_s=0.25)
    t_min = float(e.value.limit.split(">= ")[1].split(" s")[0])
    q1, L1, T = rt.check_setpoint(alpha_rad=a, beta_rad=b, z_m=z, duration_s=t_min * 1.02)
    with pytest.raises(ParameterError):
        rt.check_setpoint(alpha_rad=a, beta_rad=b, z_m=z, duration_s=t_min * 0.97)
    # an independent check of the speed at t_min: the profile sampled 2000 times, the legs by exact IK
    q0 = np.array([z, 0.0, 0.0])
    u = np.linspace(0.0, 1.0, 2001)
    L = rt.kin.ik_batch(q0 + unit_profile(u)[:, :1] * (q1 - q0)).lengths
    v_peak = np.max(np.abs(np.diff(L, axis=0))) / (t_min / 2000)
    assert v_peak == pytest.approx(0.9 * rt.v_max, rel=0.02)
    # and the target's leg lengths are the exact IK of the target
    assert np.allclose(L1, rt.kin.ik(z, a, b).lengths, atol=1e-12)


# ------------------------------------------------------------------ drives.max_missed (the console's simulation)
class _SilentMru:
    """An MRU that never speaks (the runtime stays out of compensation: only the drive link matters)."""

    def __init__(self):
        from helideck.io.mru_udp import _Counts

        self.counts = _Counts()

    def poll(self, now):
        return []

    def current(self, now):
        return "STALE", None, 0.0

    def close(self):
        pass


class _FlakyBus:
    """Three drives holding their position; axis 2 leaves ``gaps`` consecutive exchanges unanswered,
    every 0.2 s."""

    def __init__(self, L0, gaps):
        from helideck.io.drives import DriveState

        self.L = np.array(L0, float)
        self.gaps, self.n = gaps, 0
        self._st = lambda x: DriveState(position_m=float(x), velocity_m_s=0.0, enabled=True, fault=False, quick_stop=False,
                                        watchdog_expired=False, target_reached=True, fault_code="NONE", force_N=0.0)

    def connect(self):
        return True

    def configure(self, wd):
        return [True] * 3

    def control(self, **kw):
        return [True] * 3

    def command(self, L):
        return [True] * 3

    def read(self):
        self.n += 1
        silent = (self.n % 20) < self.gaps and self.n > 40
        return [(True, self._st(x)) if not (i == 1 and silent) else (False, None) for i, x in enumerate(self.L)]

    def close(self):
        pass


@pytest.mark.parametrize("max_missed, gaps, lost", [(1, 1, True), (3, 2, False), (3, 3, True)])
def test_missed_answers_count_as_lost_only_beyond_max_missed(max_missed, gaps, lost, tmp_path):
    cfg = runtime_config_from_mapping({"runtime": {"scenario": "lab-prototype", "rate_hz": 100.0, "commands": ["HOME"],
                                                   "state_file": str(tmp_path / "state.json")},
                                       "drives": {"max_missed": max_missed, "watchdog_ms": 100},
                                       "record": {"enabled": False}})
    from helideck.io.runtime import VirtualClock

    # lockstep on a virtual clock: the exchange count is what is tested, not this machine's timing (on the
    # real clock a loaded run could trip the loop watchdog first)
    rt = Runtime(cfg, mru=_SilentMru(), clock=VirtualClock())
    rt._drives = _FlakyBus(rt.home, gaps)
    rt.run(1.5)
    codes = [e["code"] for e in rt.events]
    assert ("COMM_LOST" in codes) == lost, codes
    assert "HOMED" in codes  # the link was up before the gaps
