"""``make fuzz``: every atheris target of ``tests/fuzz_targets.py``, one libFuzzer campaign each, on its corpus.

Each target runs for ``-runs=1000000 -max_total_time=600`` (whichever comes first) with
``tests/fuzz_corpus/<target>/`` as its corpus: libFuzzer starts from the files there and writes every new
interesting input into it (the first corpus folder). Afterwards the folder is minimised (``-merge=1``): the
named files (``seed-*``, ``crash-*``, ``open-*``) always stay, of the inputs libFuzzer added (named by their
SHA-1) only those that still add coverage. The table at the end gives, per target, the executions, the time,
the executions per second (libFuzzer's ``stat::average_exec_per_sec``), the corpus size and the result; a
crash's input is written to ``out/fuzz/<target>-crash-<sha1>`` and the exit status is 1.

Open findings (``OPEN_FINDINGS`` in tests/fuzz_targets.py, bugs outside the harness with a reproducer in the
corpus and an xfail(strict=True) test) are tolerated and listed, so a campaign can go past them; ``--strict``
treats them as crashes. Examples::

    make fuzz                                    # all six targets, 1e6 runs or 10 minutes each
    make fuzz FUZZ_ARGS="--max-time 20 --jobs 1" # a short run, one target at a time (timings)
    .venv/bin/python tools/fuzz_all.py --targets control mcap -- -seed=7
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS_PY = ROOT / "tests" / "fuzz_targets.py"
CORPUS = ROOT / "tests" / "fuzz_corpus"
TARGETS = ("tss1", "em3000", "modbus", "modbus_tcp", "control", "console_ws", "mcap")
_HASH = re.compile(r"^[0-9a-f]{40}$")


def _targets_module():
    spec = importlib.util.spec_from_file_location("fuzz_targets", TARGETS_PY)
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fuzz_targets", mod)
    spec.loader.exec_module(mod)
    return mod


def write_seeds(overwrite: bool) -> int:
    """The named seed, crash and open-finding files of ``seed_corpus()``; returns how many were written."""
    n = 0
    for target, files in _targets_module().seed_corpus().items():
        d = CORPUS / target
        d.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            p = d / name
            if overwrite or not p.exists():
                p.write_bytes(data)
                n += 1
    return n


def _stat(out: str, key: str) -> int | None:
    m = re.findall(rf"stat::{key}:\s*(\d+)", out)
    return int(m[-1]) if m else None


def parse_log(out: str) -> dict:
    """What a libFuzzer run printed: executions, exec/s, seconds, crash artifact, open findings seen."""
    done = re.findall(r"Done (\d+) runs in (\d+) second", out)
    crash = re.findall(r"(?:Test unit written to|artifact_prefix='[^']*'; Test unit written to) (\S+)", out)
    return {"runs": _stat(out, "number_of_executed_units") or (int(done[-1][0]) if done else None),
            "exec_s": _stat(out, "average_exec_per_sec"),
            "seconds": int(done[-1][1]) if done else None,
            "crash": crash[-1] if crash else None,
            "open": sorted(set(re.findall(r"OPEN FINDING (\S+) \(tolerated\)", out)))}


def _cmd(target: str, *args: str) -> list[str]:
    return [sys.executable, str(TARGETS_PY), target, *args]


def merge(target: str, env: dict) -> None:
    """Minimise the corpus folder: keep the named files and the added inputs that still add coverage."""
    d = CORPUS / target
    named = {p.read_bytes() for p in d.iterdir() if p.is_file() and not _HASH.match(p.name)}
    with tempfile.TemporaryDirectory(prefix=f"fuzz-merge-{target}-") as tmp:
        r = subprocess.run(_cmd(target, "-merge=1", "-rss_limit_mb=8192", tmp, str(d)), cwd=ROOT, env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if r.returncode != 0:
            print(f"[{target}] merge failed (corpus left as it is):\n{r.stdout[-2000:]}", file=sys.stderr)
            return
        keep = {}
        for p in Path(tmp).iterdir():
            data = p.read_bytes()
            if data not in named:
                keep[hashlib.sha1(data).hexdigest()] = data
    for p in d.iterdir():
        if p.is_file() and _HASH.match(p.name) and p.name not in keep:
            p.unlink()
    for name, data in keep.items():
        if not (d / name).exists():
            (d / name).write_bytes(data)


def run_target(target: str, a, out_dir: Path, extra: list[str]) -> dict:
    d = CORPUS / target
    env = dict(os.environ)
    if not a.strict:
        env["HELIDECK_FUZZ_TOLERATE_OPEN"] = "1"
    flags = [str(d), f"-runs={a.runs}", f"-max_total_time={a.max_time}", "-print_final_stats=1",
             "-rss_limit_mb=8192", f"-artifact_prefix={out_dir}/{target}-", *extra]
    t0 = time.monotonic()
    log = out_dir / f"{target}.log"
    with open(log, "w") as f:
        rc = subprocess.run(_cmd(target, *flags), cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT).returncode
    res = parse_log(log.read_text(errors="replace"))
    res.update(target=target, rc=rc, wall=time.monotonic() - t0, log=log)
    if rc == 0 and not a.no_merge:
        merge(target, env)
    res["corpus"] = sum(1 for p in d.iterdir() if p.is_file())
    print(f"[{target}] rc {rc}, {res['runs']} runs, {res['exec_s']} exec/s, log {log}", flush=True)
    return res


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--targets", nargs="+", choices=TARGETS, default=list(TARGETS))
    ap.add_argument("--runs", type=int, default=1_000_000, help="libFuzzer -runs (default 1e6)")
    ap.add_argument("--max-time", type=int, default=600, help="libFuzzer -max_total_time in s (default 600)")
    ap.add_argument("--jobs", type=int, default=None, help="targets run at once (default: one per core, at most 6)")
    ap.add_argument("--strict", action="store_true", help="open findings are crashes too")
    ap.add_argument("--no-merge", action="store_true", help="keep every input libFuzzer added to the corpus")
    ap.add_argument("--write-seeds", action="store_true", help="rewrite the named corpus files from seed_corpus()")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "fuzz", help="logs and crash inputs")
    a = ap.parse_args(argv)
    if importlib.util.find_spec("atheris") is None:
        print("error: atheris is not installed (pip install -r requirements.lock)", file=sys.stderr)
        return 2
    n = write_seeds(overwrite=a.write_seeds)
    if n:
        print(f"wrote {n} named corpus files under {CORPUS.relative_to(ROOT)}")
    a.out.mkdir(parents=True, exist_ok=True)
    jobs = a.jobs or max(1, min(len(a.targets), os.cpu_count() or 1))
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), "?") if Path("/proc/cpuinfo").exists() else "?"
    print(f"fuzzing {', '.join(a.targets)}: -runs={a.runs} -max_total_time={a.max_time}, {jobs} at once, on {cpu}",
          flush=True)
    with ThreadPoolExecutor(jobs) as ex:
        results = list(ex.map(lambda t: run_target(t, a, a.out, extra), a.targets))
    print(f"\n{'target':<11} {'runs':>9} {'s':>5} {'exec/s':>7} {'corpus':>7}  result")
    bad = 0
    for r in results:
        ok = r["rc"] == 0
        bad += not ok
        what = "ok" if ok else f"CRASH (rc {r['rc']}): {r['crash'] or 'see ' + str(r['log'])}"
        if r["open"]:
            what += f"; open findings tolerated: {', '.join(r['open'])}"
        secs = r["seconds"] if r["seconds"] is not None else round(r["wall"])
        print(f"{r['target']:<11} {r['runs'] or 0:>9} {secs:>5} {r['exec_s'] or 0:>7} {r['corpus']:>7}  {what}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
