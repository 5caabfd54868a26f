"""Closed-loop engine and tracking runs: wiring checked against an independent loop, thesis results."""

import json
import math

import numpy as np
import pytest

from helideck.cli.app import main
from helideck.control.controllers import PID
from helideck.errors import ParameterError, StrokeLimitError
from helideck.studies.track import TrackSpec, run_track


def test_engine_matches_an_independent_python_loop(proto, kin):
    """Decoupled plant + PID: the numba engine equals a plain-Python loop of Controller.step + RK4."""
    spec = TrackSpec(roll_rad=math.radians(10), controller="pid", plant="decoupled", duration_s=2.0, t_move_s=1.5,
                     damping_N_s_m=4.0)
    res = run_track(proto, spec)
    m = spec.platform_mass_kg / 3
    ctrl = PID.from_poles((m,) * 3, damping_N_s_m=(4.0,) * 3, force_ff_N=(m * 9.80665,) * 3)
    x = np.concatenate([kin.home().lengths, np.zeros(3)])
    ctrl.reset(x[:3], x[3:])
    dt = spec.dt_s

    def f(x, F):
        return np.concatenate([x[3:], (F - 4.0 * x[3:]) / m - 9.80665])

    for k in range(res.t.size):
        F, _ = ctrl.step((x[:3], x[3:]), tuple(res.ref[k]), dt)
        assert F == pytest.approx(res.F_cmd[k], rel=1e-12, abs=1e-9)
        k1 = f(x, F)
        k2 = f(x + dt / 2 * k1, F)
        k3 = f(x + dt / 2 * k2, F)
        k4 = f(x + dt * k3, F)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert res.lengths[-1] == pytest.approx(x[:3] - dt * x[3:] * 0, abs=1e-6)


def test_table_5_4_ki_sags_by_g_over_kp(proto):
    """k_i = 8, no weight feedforward: the platform sags by about g / k_p = 46 mm before the slow integral acts."""
    spec = TrackSpec(roll_rad=0.0, controller="pid", plant="decoupled", gains={"kp": 212.0, "ki": 8.0, "kd": 22.0},
                     gravity_feedforward=False, duration_s=3.0)
    r = run_track(proto, spec)
    sag = -r.tracking_error()[:, 0].min()
    assert sag == pytest.approx(9.80665 / 212.0, rel=0.05)
    r800 = run_track(proto, TrackSpec(controller="pid", plant="decoupled", gravity_feedforward=False, duration_s=3.0))
    assert abs(r800.tracking_error()[-1, 0]) < 1e-4


@pytest.mark.parametrize("mass, share", [(9.0, 3.0), (56.1, 18.7)])
def test_identification_runs_of_the_thesis(proto, mass, share):
    """§5.5: wood 9 kg and aluminium 56.1 kg, guesses 8, 30, 20 kg -> the true share per actuator."""
    spec = TrackSpec(z_m=0.66, controller="adaptive-pid", plant="rigid", platform_mass_kg=mass, controller_mass_kg=8.9,
                     identify=True, initial_masses_kg=(8.0, 30.0, 20.0), duration_s=3.0, t_move_s=2.0)
    r = run_track(proto, spec)
    m = r.metrics
    assert m["true_mass_kg"] == pytest.approx([share] * 3, rel=1e-9)  # static share = M/3 at home (statics)
    assert m["identified_mass_kg"] == pytest.approx([share] * 3, rel=0.01)
    assert max(m["identification_settle_s"]) < 0.3


def test_identification_restarts_after_a_mass_step(proto):
    spec = TrackSpec(z_m=0.66, controller="adaptive-pid", plant="rigid", platform_mass_kg=9.0, controller_mass_kg=8.9,
                     identify=True, duration_s=5.0, t_move_s=4.5, mass_step=(3.0, 47.1))
    r = run_track(proto, spec)
    assert r.metrics["identified_mass_kg"] == pytest.approx([18.7] * 3, rel=0.02)
    assert max(r.metrics["identification_settle_s"]) - 3.0 < 0.3
    before = r.mass_hat[r.t < 2.9]
    assert before[-1] == pytest.approx([3.0] * 3, rel=0.02)


def test_reduced_and_rigid_agree_when_legs_are_tracked(proto):
    for plant in ("reduced", "rigid"):
        r = run_track(proto, TrackSpec(roll_rad=math.radians(12), pitch_rad=math.radians(-5), plant=plant,
                                       duration_s=7.0))
        assert r.pose[-1, 3] == pytest.approx(math.radians(12), abs=1e-6)
        assert r.pose[-1, 4] == pytest.approx(math.radians(-5), abs=1e-6)


@pytest.mark.parametrize("plant, controller", [("reduced", "pid"), ("rigid", "gpi"), ("rigid", "adrc")])
def test_fast_integrator_matches_rk4(proto, plant, controller):
    """The semi-implicit Euler mode (one model evaluation per step) stays within 5 um and 1e-3 deg of RK4."""
    kw = dict(roll_rad=math.radians(10), pitch_rad=math.radians(-10), controller=controller, plant=plant)
    a = run_track(proto, TrackSpec(**kw, integrator="rk4"))
    b = run_track(proto, TrackSpec(**kw, integrator="semi-implicit-euler"))
    assert np.abs(a.lengths - b.lengths).max() < 5e-6
    assert np.degrees(np.abs(a.pose[:, 3:5] - b.pose[:, 3:5])).max() < 1e-3
    assert np.abs(a.lengths - b.lengths).max() > 0  # really a different integrator


def test_la23_cannot_follow_a_5_s_move(proto):
    """At ~5 mm/s the LA23 needs ~15 s for 10 deg of roll: the run shows it (speed limit flagged)."""
    r = run_track(proto, TrackSpec(roll_rad=math.radians(10), actuator="linak-la23", duration_s=6.0))
    assert abs(r.metrics["final_attitude_error_deg"]["roll"]) > 2.0
    assert np.abs(r.ldot[r.t > 0.2]).max() < 0.0055  # after the nut has taken up the load


def test_result_netcdf_round_trip(proto, tmp_path):
    from scipy.io import netcdf_file

    r = run_track(proto, TrackSpec(roll_rad=0.1, duration_s=0.5, t_move_s=0.3, t_start_s=0.1))
    p = r.to_netcdf(tmp_path / "run.nc")
    with netcdf_file(p, "r", mmap=False) as f:
        assert f.variables["lengths"].units == b"m"
        assert f.variables["F_act"][:].shape == (r.t.size, 3)
        assert np.array_equal(f.variables["lengths"][:], r.lengths)
        assert json.loads(f.inputs)["spec"]["controller"] == "pid"


def test_track_spec_bad_input(proto):
    with pytest.raises(ParameterError, match="controller"):
        TrackSpec(controller="fuzzy")
    with pytest.raises(ParameterError, match="platform_mass_kg"):
        TrackSpec(platform_mass_kg=0.0)
    with pytest.raises(ParameterError, match="gain"):
        run_track(proto, TrackSpec(gains={"kq": 1.0}))
    with pytest.raises(StrokeLimitError):
        run_track(proto, TrackSpec(roll_rad=math.radians(14), pitch_rad=math.radians(14)))
    with pytest.raises(ParameterError, match="dt"):
        run_track(proto, TrackSpec(controller="adrc", gains={"omega_c": 100.0, "omega_o": 400.0}, dt_s=0.005))


def _run(capsys, *args):
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_track_json_keys(capsys):
    rc, out, err = _run(capsys, "track", "--roll", "15", "--pitch", "0", "--controller", "gpi", "--plant", "reduced",
                        "--json")
    d = json.loads(out)
    assert rc == 0 and set(d) == {"max_tracking_error_m", "final_attitude_error_deg", "peak_force_N"}
    assert set(d["final_attitude_error_deg"]) == {"roll", "pitch"} and len(d["peak_force_N"]) == 3
    rc, out, err = _run(capsys, "track", "--pitch", "10", "--controller", "pid", "--plant", "rigid", "--identify",
                        "--initial-masses", "8", "30", "20", "--platform-mass", "9", "--json")
    d = json.loads(out)
    assert rc == 0 and set(d) == {"max_tracking_error_m", "final_attitude_error_deg", "peak_force_N",
                                  "true_mass_kg", "identified_mass_kg", "identification_settle_s"}


@pytest.mark.parametrize("args, needle", [
    (["--controller", "fuzzy"], "--controller = 'fuzzy'"),
    (["--plant", "mujoco2"], "--plant = 'mujoco2'"),
    (["--platform-mass", "-1"], "--platform-mass = -1"),
    (["--gain", "kx=1"], "gain = 'kx'"),
    (["--gain", "kp"], "--gain = 'kp'"),
    (["--roll", "14", "--pitch", "14"], "stroke"),
    (["--roll", "20"], "--roll = 20"),
    (["--dt", "0.1"], "--dt = 0.1"),
    (["--integrator", "euler"], "--integrator = 'euler'"),
    (["--actuator", "nope"], "nope"),
])
def test_cli_track_bad_input(capsys, args, needle):
    rc, out, err = _run(capsys, "track", *args)
    assert rc == 2 and out == "" and err.count("\n") == 1 and needle in err, err
