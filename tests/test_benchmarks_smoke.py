"""The benchmark script runs and reports every figure the issue names (no timing asserted here)."""

import json
import subprocess
import sys
from pathlib import Path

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
