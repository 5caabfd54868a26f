"""Time-domain campaign throughput (issue 7 part 2): simulate_task on 1 vs 2 dask workers, per-task overhead,
and a projection for a year-scale campaign.

    .venv/bin/python benchmarks/bench_campaign.py [--quick | --smoke]

What runs: :func:`helideck.io.campaign.run_campaign` of :func:`~helideck.studies.campaign.simulate_task`
cases (the full nonlinear run: deck motion, MRU, compensation references, the MuJoCo virtual prototype at
1 kHz with the adaptive PID and the identifier, the metrics) on a ``distributed.LocalCluster`` of 1, then 2,
single-threaded worker processes, writing every result to a Parquet store on the worker. The cases are the
shipped default scenario (NATO SS5, 10 kn, no touchdown), ``duration_s`` = 120 s (60 s with ``--quick``),
seeds 1..M: the same work per case, so the speed-up is not blurred by an unbalanced tail. Every worker is
warmed first (one 20 s simulate_task, twice: numba compiles ~10 s once per process; the second gives a
point for the cost line). Per-task overhead: the client-side wall time per task (``run_wall x workers /
tasks``) against the task's own runtime measured inside the worker; the absolute overhead is measured
again with 200 tiny ``deck_statistics_task`` cases. Projection: 100 sea states x 24 headings x 3 speeds x 10
seeds = 72 000 cases of a 20-minute simulate_task: measured directly on a warm worker (``--quick``:
extrapolated on the line through the 20 s and the task-duration costs, and said so).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from _machine import cpu_name  # noqa: E402

from helideck.io.campaign import run_campaign  # noqa: E402
from helideck.studies.campaign import deck_statistics_task, simulate_task  # noqa: E402

BASE = {"hs_m": 3.25, "tp_s": 9.7, "gamma": 3.3, "heading_deg": 135.0, "speed_kn": 10.0}
YEAR = {"sea_states": 100, "headings": 24, "speeds": 3, "seeds": 10}


def _warm(duration_s: float = 20.0) -> dict:
    """On a worker: compile (first call), then time a warm call."""
    import resource

    t0 = time.perf_counter()
    simulate_task({**BASE, "seed": 1000, "duration_s": duration_s})
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate_task({**BASE, "seed": 1001, "duration_s": duration_s})
    return {"first_s": first, "warm_s": time.perf_counter() - t0,
            "maxrss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def _long(duration_s: float) -> dict:
    import resource

    t0 = time.perf_counter()
    row = simulate_task({**BASE, "seed": 2000, "duration_s": duration_s})
    return {"wall_s": time.perf_counter() - t0, "sim_runtime_s": row["sim_runtime_s"],
            "maxrss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def _dir_bytes(path: str) -> int:
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(path) for f in fs)


def one_run(client, n_workers: int, cases: list[dict], store: str) -> dict:
    """One campaign of ``cases`` on ``client``'s warm workers, into a fresh store."""
    rep = run_campaign(cases, simulate_task, store, scheduler=client)
    assert rep.ok == len(cases), rep.failures
    rt = sorted(rep.runtimes_s.values())
    mean_rt = sum(rt) / len(rt)
    per_task_wall = rep.run_wall_s * n_workers / len(cases)
    return {"run_wall_s": rep.run_wall_s, "throughput_tasks_per_s": len(cases) / rep.run_wall_s,
            "task_runtime_mean_s": mean_rt, "task_runtime_min_s": rt[0], "task_runtime_max_s": rt[-1],
            "client_wall_per_task_s": per_task_wall, "overhead_per_task_s": per_task_wall - mean_rt,
            "overhead_pct": 100.0 * (per_task_wall - mean_rt) / mean_rt,
            "store_bytes_per_task": _dir_bytes(store) / len(cases), "tasks_per_worker": sorted(rep.workers.values())}


def measure(cases: list[dict], tmp: str, rounds: int, long_s: float | None, smoke: bool = False) -> dict:
    """A 1-worker and a 2-worker LocalCluster side by side, both warmed; the campaign alternately on each
    (``rounds`` times: the host's speed drifts, so the best round of each is compared)."""
    from contextlib import ExitStack

    from distributed import Client, LocalCluster

    out: dict = {}
    with ExitStack() as stack:
        clients = {}
        for n in (1, 2):
            cl = stack.enter_context(LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                  dashboard_address="127.0.0.1:0"))
            clients[n] = stack.enter_context(Client(cl))
            t0 = time.perf_counter()
            warm = clients[n].run(_warm)
            out[n] = {"workers": n, "tasks": len(cases), "task_duration_s": cases[0]["duration_s"],
                      "warmup_wall_s": time.perf_counter() - t0, "warmup": list(warm.values()), "rounds": []}
        for r in range(rounds):
            for n in (1, 2):
                out[n]["rounds"].append(one_run(clients[n], n, cases, os.path.join(tmp, f"store_{n}_{r}")))
        for n in (1, 2):
            best = max(out[n]["rounds"], key=lambda x: x["throughput_tasks_per_s"])
            out[n].update(best)
        c2 = clients[2]
        tiny = [{"hs_m": 2.0, "tp_s": 8.0, "heading_deg": 180.0, "seed": i, "duration_s": 600.0, "rate_hz": 10.0}
                for i in range(20 if smoke else 200)]
        r2 = run_campaign(tiny, deck_statistics_task, os.path.join(tmp, "tiny"), scheduler=c2)
        m2 = sum(r2.runtimes_s.values()) / len(tiny)
        w2 = r2.run_wall_s * 2 / len(tiny)
        out[2]["tiny_tasks"] = {"tasks": len(tiny), "task_runtime_mean_s": m2, "client_wall_per_task_s": w2,
                                "overhead_per_task_ms": 1e3 * (w2 - m2)}
        if long_s is not None:
            w = next(iter(c2.scheduler_info()["workers"]))
            out[2]["long_run"] = {"duration_s": long_s, **c2.run(_long, long_s, workers=[w])[w]}
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="the script's own check (tests): 2 tasks of 25 s, 1 round; "
                    "figures meaningless")
    a = ap.parse_args()
    import distributed
    import mujoco
    import numba

    a.quick = a.quick or a.smoke
    n_tasks = 2 if a.smoke else 4 if a.quick else 8
    dur = 25.0 if a.smoke else 60.0 if a.quick else 120.0
    cases = [{**BASE, "seed": s, "duration_s": dur} for s in range(1, n_tasks + 1)]
    machine = {"cpu": cpu_name(), "platform": platform.platform(), "cores": len(os.sched_getaffinity(0))
               if hasattr(os, "sched_getaffinity") else os.cpu_count(), "python": platform.python_version(),
               "distributed": distributed.__version__, "mujoco": mujoco.__version__, "numba": numba.__version__}
    rounds = 1 if a.smoke else 2 if a.quick else 3
    with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
        m = measure(cases, tmp, rounds, None if a.quick else 1200.0, smoke=a.smoke)
    one, two = m[1], m[2]

    speedup = two["throughput_tasks_per_s"] / one["throughput_tasks_per_s"]
    # what the tasks' own runtimes allow: two at once, each slowed by the machine's contention (shared
    # caches, memory bandwidth, the host's load on the VM's vCPUs), not by dask
    allowed = 2.0 * one["task_runtime_mean_s"] / two["task_runtime_mean_s"]
    # cost of a 20-minute case: measured, or on the line through (20 s, warm) and (dur, task mean)
    t20 = sum(w["warm_s"] for w in two["warmup"]) / len(two["warmup"])
    slope = (two["task_runtime_mean_s"] - t20) / (dur - 20.0)
    extrapolated = t20 + slope * (1200.0 - 20.0)
    if "long_run" in two:
        cost, how = two["long_run"]["wall_s"], "measured: one 1200 s simulate_task on a warm worker"
    elif slope > 0.0:
        cost, how = extrapolated, (f"extrapolated (--quick): the line through the 20 s ({t20:.3f} s) and "
                                   f"{dur:g} s ({two['task_runtime_mean_s']:.3f} s) costs")
    else:
        # the two costs are closer than the machine's noise (--smoke: 20 s against 25 s): the line would
        # extrapolate to a negative cost, so the task's cost is scaled in proportion to its duration
        cost = two["task_runtime_mean_s"] * 1200.0 / dur
        how = (f"scaled in proportion (--quick): the {dur:g} s task's cost ({two['task_runtime_mean_s']:.3f} s) x "
               f"1200/{dur:g}; the line through the 20 s cost ({t20:.3f} s) had a slope <= 0 (noise)")
    n_cases = math.prod(YEAR.values())
    overhead_frac = max(two["overhead_pct"], 0.0) / 100.0
    per_case = cost * (1.0 + overhead_frac)
    cpu_h = n_cases * per_case / 3600.0
    proj = {"cases": n_cases, **YEAR, "case_duration_s": 1200.0, "cost_per_case_s": cost, "cost_basis": how,
            "extrapolated_cost_per_case_s": extrapolated, "overhead_pct_applied": 100.0 * overhead_frac,
            "worker_hours": cpu_h,
            "wall_hours_on_N_workers": {str(n): cpu_h / n for n in (2, 16, 64, 256)},
            "store_GB": n_cases * two["store_bytes_per_task"] / 1e9,
            "worker_maxrss_MB": two.get("long_run", {}).get("maxrss_MB")}
    res = {"machine": machine, "quick": a.quick, "one_worker": one, "two_workers": two, "speedup_2_vs_1": speedup,
           "speedup_allowed_by_task_runtimes": allowed, "scheduling_efficiency": speedup / allowed,
           "projection_year": proj}

    print(f"machine: {machine['cpu']} | {machine['platform']} | {machine['cores']} cores | "
          f"distributed {machine['distributed']} | mujoco {machine['mujoco']}")
    print(f"task: simulate_task, default scenario, {dur:g} s simulated, no touchdown; {n_tasks} tasks per run")
    for r in (one, two):
        print(f"{r['workers']} worker(s): {r['throughput_tasks_per_s']:6.3f} tasks/s  (wall {r['run_wall_s']:.2f} s;"
              f" task {r['task_runtime_mean_s']:.3f} s mean on the worker, {r['client_wall_per_task_s']:.3f} s per task"
              f" on the client: overhead {r['overhead_pct']:+.2f} %)   warm-up {r['warmup_wall_s']:.1f} s; rounds "
          + " ".join(f"{x['throughput_tasks_per_s']:.3f}" for x in r["rounds"]))
    print(f"speed-up 2 vs 1 workers: {speedup:.2f}x (best of {rounds} alternating rounds each; target >= 1.7x); "
          f"the tasks' own runtimes allow {allowed:.2f}x (a task takes {two['task_runtime_mean_s']:.3f} s beside "
          f"another, {one['task_runtime_mean_s']:.3f} s alone): scheduling efficiency {100 * speedup / allowed:.1f} %")
    print(f"per-task overhead: {two['overhead_pct']:+.2f} % of the task time on 2 workers (target < 5 %); "
          f"{two['tiny_tasks']['overhead_per_task_ms']:.1f} ms absolute per task "
          f"({two['tiny_tasks']['tasks']} deck_statistics_task of {1e3 * two['tiny_tasks']['task_runtime_mean_s']:.1f} ms)")
    print(f"year-scale campaign: {n_cases} cases x 20 min: {cost:.2f} s per case ({how}); "
          f"{cpu_h:.0f} worker-hours; " + ", ".join(f"{n} workers {h:.1f} h" for n, h in
                                                    proj["wall_hours_on_N_workers"].items())
          + f"; store ~{proj['store_GB']:.2f} GB")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
