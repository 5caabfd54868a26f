"""The benchmark script runs and reports every figure the issue names (no timing asserted here)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_bench_kinematics_quick_runs():
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_kinematics.py"), "--quick"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    res = json.loads(out[out.index("{"):])
    assert res["fk_vs_fsolve"]["same_solution"] is True
    for key in ("fk_batch", "fk_warm_single_call_us", "fk_vs_fsolve", "ik_batch", "machine"):
        assert key in res
    assert res["fk_batch"]["ok_fraction"] > 0.9


@pytest.mark.long  # make test-long (issue 20: the suite's time)
def test_bench_waves_quick_runs():
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_waves.py"), "--quick"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    res = json.loads(out[out.index("{"):])
    a, b, c = res["a_3h_10Hz_1ch"], res["b_30min_100Hz_6ch"], res["c_deck_motion_30min_100Hz"]
    assert a["samples"] == 108000 and c["samples"] == 180000 and b["channels"] == 6
    # the FFT path agrees with the naive sum of cosines on the subset it was checked on
    assert a["max_abs_diff_vs_naive_on_subset_m"] < 1e-9 and b["max_abs_diff_vs_naive_on_subset"] < 1e-9
    assert abs(a["variance_rel_error_vs_hs2_16"]) < 0.03
    for k in ("ours_elevation_s", "naive_numpy_s_extrapolated", "ratio_naive_over_ours_elevation"):
        assert a[k] > 0
    assert c["ours_sea_state_deck_motion_s"] > 0 and c["ratio_naive_over_ours"] > 0


@pytest.mark.long  # make test-long (issue 20: the suite's time)
def test_bench_operability_quick_runs():
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_operability.py"), "--quick"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    res = json.loads(out[out.index("{"):])
    assert res["cases"] == res["sea_states"] * res["headings"] * res["speeds"] > 10000
    for k in ("ours_cases_per_s", "with_feasibility_cases_per_s", "per_case_loop_cases_per_s", "ratio_ours_over_loop"):
        assert res[k] > 0
    assert "cpu" in res["machine"]


@pytest.mark.long  # make test-long (issue 20: the suite's time)
def test_bench_campaign_smoke_runs():
    """The campaign benchmark on real 1- and 2-worker LocalClusters (tiny: its figures are not checked)."""
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_campaign.py"), "--smoke"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    res = json.loads(out[out.index("\n{") + 1:])
    assert res["one_worker"]["tasks"] == res["two_workers"]["tasks"] == 2
    for k in ("speedup_2_vs_1", "scheduling_efficiency"):
        assert res[k] > 0
    pr = res["projection_year"]
    assert pr["cases"] == 100 * 24 * 3 * 10 and pr["cost_per_case_s"] > 0 and pr["wall_hours_on_N_workers"]["64"] > 0


@pytest.mark.long  # make test-long (issue 20: the suite's time)
def test_bench_optimise_quick_runs():
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_optimise.py"), "--quick"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    res = json.loads(out[out.index("\n{") + 1:])
    for name in ("lab", "full-scale"):
        e = res[f"evaluation_{name}"]
        assert e["ms_per_evaluation"] > 0 and e["ratio_scalar_over_ours"] > 0 and e["envelope_poses"] > 0
        n = res[f"nsga2_{name}"]
        assert n["evaluations"] >= n["population"] and n["wall_s"] > 0


@pytest.mark.long  # make test-long (issue 20: the suite's time)
def test_bench_forward_speed_quick_runs(tmp_path):
    """Issue 16's figures: the forward-speed set's cost per speed, interp at speed vs the table, and the
    equivalent roll damping per sea state (with its iterations and the zeta table)."""
    out = tmp_path / "bfs.json"
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_forward_speed.py"), "--quick", "--json", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    res = json.loads(out.read_text())
    assert res["forward_speed_set_s"] > 0 and res["set_points"] == 40 * 24
    assert res["interp_4000_at_10kn_s"] > 0 and res["interp_4000_at_0kn_s"] > 0
    for r in res["roll_damping"].values():
        assert r["iterations"] >= 1 and 0.005 < r["zeta_equivalent"] < 0.3
    assert [row["hs_m"] for row in res["zeta_table"]] == [1.0, 2.0, 3.25, 4.5, 6.0]
