"""The CLI: stable JSON keys, values equal to the library, one-line errors with exit code 2."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helideck.cli.app import main
from helideck.dynamics import payload_forces


def run(capsys, *args):
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


def test_ik_json(capsys, kin):
    rc, out, err = run(capsys, "ik", "--roll", "10", "--pitch", "-5", "--json")
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert set(d) == {"model", "lengths_m", "pose"}  # stable keys: other tools read them
    assert set(d["pose"]) == {"x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "yaw_deg"}
    r = kin.ik(0.6131, math.radians(10), math.radians(-5))
    assert d["lengths_m"] == pytest.approx(list(r.lengths), abs=1e-15)
    assert d["pose"]["y_m"] == pytest.approx(r.pose[1], abs=1e-15)
    assert d["model"] == "exact"


def test_ik_thesis_json_uses_published_centre(capsys):
    rc, out, _ = run(capsys, "ik", "--roll", "15", "--pitch", "0", "--model", "thesis", "--json")
    d = json.loads(out)
    assert rc == 0 and d["model"] == "thesis"
    assert d["lengths_m"] == pytest.approx([0.6131, 0.5010, 0.7256], abs=5e-5)  # Table 5.1 row 1
    assert d["pose"]["z_m"] == pytest.approx(0.6131 * math.cos(math.radians(15)), abs=1e-12)  # (4.7)


def test_fk_json_round_trip(capsys, kin):
    r = kin.ik(0.62, math.radians(-7), math.radians(9))
    rc, out, _ = run(capsys, "fk", "--lengths", *(repr(float(v)) for v in r.lengths), "--json")
    d = json.loads(out)
    assert rc == 0
    assert set(d) == {"pose", "leg_angles_deg", "iterations", "residual"}
    assert d["pose"]["roll_deg"] == pytest.approx(-7, abs=1e-9)
    assert d["pose"]["pitch_deg"] == pytest.approx(9, abs=1e-9)
    assert d["leg_angles_deg"] == pytest.approx(list(np.degrees(r.leg_angles)), abs=1e-9)
    assert isinstance(d["iterations"], int) and d["residual"] < 1e-12


def test_fk_thesis_model_table_5_2(capsys):
    rc, out, _ = run(capsys, "fk", "--lengths", "0.4920", "0.6224", "0.7254", "--model", "thesis", "--json")
    d = json.loads(out)
    assert rc == 0
    assert d["leg_angles_deg"] == pytest.approx([87.36, 91.72, 88.04], abs=0.01)
    assert d["pose"]["roll_deg"] == pytest.approx(6.81, abs=0.02)
    assert d["iterations"] == 10


def test_statics_json(capsys, proto, kin):
    rc, out, _ = run(capsys, "statics", "--mass", "716.66", "--gravity", "9.81", "--json")
    assert rc == 0
    assert set(json.loads(out)) == {"forces_N"}
    assert json.loads(out)["forces_N"] == pytest.approx([2343.5] * 3, abs=0.05)
    rc, out, _ = run(capsys, "statics", "--mass", "100", "--roll", "5", "--pitch", "-3", "--at", "0.1", "0.05",
                     "--json")
    ref = payload_forces(proto.geometry, kin.ik(0.6131, math.radians(5), math.radians(-3)).pose, 100, (0.1, 0.05, 0))
    assert json.loads(out)["forces_N"] == pytest.approx(list(ref.forces_N), rel=1e-12)
    rc, out, _ = run(capsys, "statics", "--mass", "300", "--helicopter", "--json")
    d = json.loads(out)
    assert rc == 0 and len(d["tyre_loads_N"]) == 4 and sum(d["tyre_loads_N"]) == pytest.approx(300 * 9.80665)


def test_workspace_and_singularity_json(capsys, tmp_path):
    rc, out, _ = run(capsys, "workspace", "--stroke", "0.30", "--n-z", "5", "--plot", str(tmp_path / "w.png"), "--json")
    d = json.loads(out)
    assert rc == 0 and d["dof_kutzbach_grubler"] == 3
    assert d["heave_range_m"] == pytest.approx([0.4631, 0.7631], abs=1e-8)
    assert (tmp_path / "w.png").stat().st_size > 1000
    rc, out, _ = run(capsys, "singularity", "--preset", "conventional", "--n", "21", "--json")
    d = json.loads(out)
    assert rc == 0 and d["workspace"]["wrench_sigma_min"] > 0.5


BAD = [
    (["ik", "--roll", "nan", "--pitch", "0"], "--roll = nan"),
    (["ik", "--roll", "0", "--pitch", "inf"], "--pitch = inf"),
    (["ik", "--roll", "20", "--pitch", "0"], "--roll = 20"),
    (["ik", "--roll", "14", "--pitch", "14"], "stroke"),
    (["ik", "--roll", "0", "--pitch", "0", "--z", "-1"], "z = -1"),
    (["ik", "--roll", "0", "--pitch", "0", "--model", "magic"], "--model"),
    (["fk", "--lengths", "0.9", "0.6", "0.6"], "l1 = 0.9"),
    (["fk", "--lengths", "0.6", "nan", "0.6"], "--lengths[2] = nan"),
    (["statics", "--mass", "-5"], "--mass = -5"),
    (["statics", "--mass", "0"], "--mass = 0"),
    (["ik", "--roll", "0", "--pitch", "0", "--preset", "nope"], "preset = 'nope'"),
    (["ik", "--roll", "0"], "--pitch"),
    (["ik", "--roll", "abc", "--pitch", "0"], "--roll"),
    (["ik", "--roll", "1e308", "--pitch", "0"], "--roll = 1e+308"),
    (["ik", "--roll", "10", "--pitch", "0", "--z", "5", "--model", "thesis"], "l1 = 5"),
    (["ik", "--roll", "10", "--pitch", "0", "--z", "0.3", "--model", "thesis"], "stroke"),
    (["fk", "--lengths", "0.4631", "0.7631", "0.7631", "--model", "thesis"], "pitch = 23.8"),
    (["fk", "--lengths", "0.4631", "0.7631", "0.7631"], "pitch"),
    (["fk", "--lengths", "0.6", "0.6", "0.6", "--model", "x"], "--model = 'x'"),
    (["fk", "--lengths", "-0.6", "0.6", "0.6"], "l1 = -0.6"),
    (["statics", "--mass", "1", "--at", "5", "5"], "--at = '(5, 5)'"),
    (["statics", "--mass", "1", "--at", "nan", "0"], "--at[1] = nan"),
    (["statics", "--mass", "300", "--helicopter", "--gear-scale", "0.5"], "tyre FL position"),
    (["workspace", "--stroke", "0.5"], "--stroke = 0.5"),
    (["workspace", "--n-z", "0"], "--n-z = 0"),
    (["singularity", "--z", "5"], "--z = 5"),
    (["singularity", "--z", "0"], "--z = 0"),
    (["singularity", "--n", "2"], "--n = 2"),
    (["singularity", "--span", "95"], "--span = 95"),
]


@pytest.mark.parametrize("args, needle", BAD)
def test_bad_input_is_one_line_and_exit_2(capsys, args, needle):
    rc, out, err = run(capsys, *args)
    assert rc == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert needle in err
    assert "Traceback" not in err


def _cfg(tmp_path, text):
    p = tmp_path / "d.toml"
    p.write_text(text)
    return str(p)


GOOD = """
name = "mine"
[geometry]
base_radius_m = 0.5013
platform_radius_m = 0.5013
home_height_m = 0.6131
[limits]
retracted_length_m = 0.4631
stroke_m = 0.30
usable_stroke_m = 0.27
"""


@pytest.mark.parametrize(
    "text, needle",
    [
        (GOOD.replace("stroke_m = 0.30", "stroke_m = -0.30"), "limits.stroke_m = -0.3"),
        (GOOD.replace("base_radius_m = 0.5013", "base_radius_m = 0"), "geometry.base_radius_m = 0"),
        (GOOD + "colour = 'red'\n", "colour"),
        (GOOD.replace("[limits]", "[limits]\nwhatever = 1"), "limits.whatever"),
        (GOOD.replace("home_height_m = 0.6131", "home_height_m = 1.5"), "home leg length l1"),
        ("name = [", "valid TOML"),
        (GOOD.replace("base_radius_m = 0.5013", 'base_radius_m = "0.5013"'), "geometry.base_radius_m = '0.5013'"),
        (GOOD.replace("stroke_m = 0.30", "stroke_m = true"), "limits.stroke_m = True is invalid: must be a number"),
        (GOOD.replace("usable_stroke_m = 0.27", "usable_stroke_m = 0.5"), "usable_stroke_m <= stroke_m"),
        (GOOD.replace("[limits]\n", "[limits]\nleg_tilt_max_deg = 95\n"), "limits.leg_tilt_max_deg = 95"),
    ],
)
def test_bad_config_is_one_line(capsys, tmp_path, text, needle):
    rc, out, err = run(capsys, "ik", "--roll", "0", "--pitch", "0", "--config", _cfg(tmp_path, text))
    assert rc == 2 and out == "" and err.count("\n") == 1 and needle in err, err


def test_good_config_and_missing_file(capsys, tmp_path):
    rc, out, _ = run(capsys, "ik", "--roll", "3", "--pitch", "4", "--config", _cfg(tmp_path, GOOD), "--json")
    assert rc == 0 and json.loads(out)["lengths_m"]
    rc, _, err = run(capsys, "ik", "--roll", "3", "--pitch", "4", "--config", str(tmp_path / "none.toml"))
    assert rc == 2 and "an existing design file" in err


def test_console_script_subprocess_no_traceback(tmp_path):
    """The installed entry point, as a user runs it."""
    exe = Path(sys.executable).with_name("helideck")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "nb"))
    p = subprocess.run([str(exe), "fk", "--lengths", "1", "1", "1"], capture_output=True, text=True, env=env)
    assert p.returncode == 2 and p.stdout == "" and p.stderr.startswith("error: l1 = 1 ")
    assert p.stderr.count("\n") == 1


@pytest.mark.long  # the whole `helideck reproduce` (70 s on a fresh clone): make test-long; the tables' values are tested one by one
def test_reproduce_writes_every_table(tmp_path, capsys):
    out = tmp_path / "rep"
    rc, stdout, _ = run(capsys, "reproduce", "--out", str(out), "--json")
    assert rc == 0
    s = json.loads(stdout)["summary"]
    assert s["table_5_1_max_abs_diff_m"] <= 5e-5
    assert s["table_5_2_max_abs_diff_phi_deg"] <= 0.01
    assert s["table_5_2_max_abs_diff_angle_deg"] <= 0.02
    for key in ("table_5_1_ik", "table_5_2_fk", "statics_4_6", "tyre_4_7", "mobility_4_2",
                "discrepancy_published_ik", "workspace_5_3", "singularity_verdict", "helicopter_loads"):
        assert (out / "tables" / f"{key}.md").exists() and (out / "tables" / f"{key}.csv").exists()
    for fig in ("discrepancy.png", "singularity.png", "workspace_prototype.png", "table_5_2_diff.png"):
        assert (out / "figures" / fig).stat().st_size > 5000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["provenance"]["versions"]["numpy"]
    assert not list(out.rglob("*.part"))


def test_reproduce_refuses_a_non_thesis_layout(capsys, tmp_path):
    rc, out, err = run(capsys, "reproduce", "--preset", "conventional", "--out", str(tmp_path / "r"))
    assert rc == 2 and err.startswith("error: orientation = 'radial'") and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    "args_fn, needle",
    [
        (lambda d: ["reproduce", "--out", str(d / "afile")], "must be a directory"),
        (lambda d: ["workspace", "--n-z", "3", "--plot", str(d)], "is a directory"),
        (lambda d: ["workspace", "--n-z", "3", "--plot", str(d / "no" / "x.png")], "the folder does not exist"),
    ],
)
def test_unwritable_outputs_are_one_line(capsys, tmp_path, args_fn, needle):
    (tmp_path / "afile").write_text("x")
    rc, out, err = run(capsys, *args_fn(tmp_path))
    assert rc == 2 and err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "no").exists()


def test_output_files_are_world_readable(tmp_path, capsys):
    rc, _, _ = run(capsys, "workspace", "--n-z", "3", "--plot", str(tmp_path / "w.png"))
    assert rc == 0 and (tmp_path / "w.png").stat().st_mode & 0o044 == 0o044


def test_touchdown_cli_writes_report_video_and_keyframes(capsys, tmp_path):
    vid = tmp_path / "landing.gif"
    rc, out, err = run(capsys, "touchdown", "--duration", "0.6", "--drop-height", "0.1", "--offset-x", "0.03",
                       "--video", str(vid), "--keyframes", str(tmp_path / "kf"), "--fps", "10",
                       "--render-backend", "software", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["touchdown_time_s"] == pytest.approx(0.1, abs=0.005)
    assert d["visual"]["backend"] == "software" and d["visual"]["frames"] == 6
    assert vid.stat().st_size > 0 and len(list((tmp_path / "kf").glob("frame_t*.png"))) >= 2


@pytest.mark.parametrize("args, name", [
    (["--video", "x.avi"], "--video"),
    (["--deck-roll", "20"], "--deck-roll"),
    (["--sink-rate", "3"], "--sink-rate"),
    (["--offset-x", "0.4"], "tyre"),
    (["--render-backend", "vulkan"], "--render-backend"),
])
def test_touchdown_cli_bad_input_one_line(capsys, args, name):
    rc, out, err = run(capsys, "touchdown", "--duration", "0.6", *args)
    assert rc == 2 and err.count("\n") == 1 and name in err and "Traceback" not in err
