"""A loopback rig for the runtime tests: simulated drives (Modbus TCP), a simulated MRU stream (UDP) and
the runtime, started and stopped by the tests (issue 9)."""

from __future__ import annotations

import dataclasses
import json
import math
import socket
import threading
import time
from pathlib import Path

import numpy as np

from helideck.io.drives import DriveBus, SimDrives
from helideck.io.mru_udp import FaultPlan, MruReceiver, encode_stream, stream_udp
from helideck.io.runtime import Runtime, runtime_config_from_mapping, scenario_mru_samples

SCENARIO = "default"


def calm_scenario(tmp_path: Path) -> str:
    """The default scenario in a calmer sea (Hs 2 m) with the heave limited to 60 % of the actuators'
    speed: the fault tests must see the faults they inject, not a speed limit reached on a busy machine."""
    import tomli_w

    from helideck.studies.scenario import load_shipped_scenario

    sc = load_shipped_scenario("default").replace(**{"sea.hs_m": 2.0, "compensation.speed_fraction": 0.6})
    d = {k: v for k, v in sc.to_dict().items() if v is not None}
    d.pop("touchdown", None)
    p = tmp_path / "calm.toml"
    p.write_text(tomli_w.dumps(_drop_none(d)))
    return str(p)


def _drop_none(d):
    return {k: (_drop_none(v) if isinstance(v, dict) else v) for k, v in d.items() if v is not None}


def config(tmp_path: Path, **over) -> dict:
    c = {"runtime": {"rate_hz": 200.0, "scenario": calm_scenario(tmp_path), "commands": ["HOME", "START"], "fade_s": 2.0},
         "mru": {"url": "udp://127.0.0.1:9"},
         "drives": {"url": "modbus://127.0.0.1:9", "watchdog_ms": 100, "timeout_ms": 20.0},
         "supervisor": {"hold_s": 0.3, "recover_s": 0.5},
         "record": {"folder": str(tmp_path / "rec")}}
    for k, v in over.items():
        c.setdefault(k, {}).update(v)
    return c


class Rig:
    """Drives, MRU and runtime in this process (threads); ``start()``, then ``rt.command``, ``wait_state``."""

    def __init__(self, tmp_path: Path, *, plan: FaultPlan = FaultPlan(), duration_s: float = 12.0,
                 samples_hook=None, drives_offset_m: float = 0.0, cfg: dict | None = None, mru_delay_s: float = 0.0,
                 v_max: float | None = None, a_max: float = 30.0) -> None:
        self.cfg = runtime_config_from_mapping(cfg or config(tmp_path))
        self.rt = Runtime(self.cfg)
        home = self.rt.home
        lim = self.rt.design.limits
        # the drives' own speed limit: the actuators' no-load speed, which the commands respect too
        self.sd = SimDrives(initial_m=tuple(home + drives_offset_m), v_max=v_max or self.rt.v_max, a_max=a_max, lo_m=lim.leg_min_m,
                            hi_m=lim.leg_max_m)
        self.rx = MruReceiver("tss1", port=0, stale_s=self.cfg.mru.stale_s)
        samples, _ = scenario_mru_samples(self.cfg.scenario, duration_s + 5.0)
        if samples_hook is not None:
            samples = samples_hook(samples)
        self.schedule = encode_stream(samples, "tss1", plan)
        self.duration_s = duration_s
        self.mru_delay_s = mru_delay_s
        self.summary = None
        self._stop_mru = threading.Event()
        self.t_mru0 = None
        self.bus = None

    def start(self) -> "Rig":
        self.sd.start()
        self.bus = DriveBus(self.sd.host, self.sd.port, timeout_s=self.cfg.drives.timeout_ms * 1e-3)
        self._rt_th = threading.Thread(target=self._run, daemon=True)
        self._rt_th.start()
        self._mru_th = threading.Thread(target=self._stream, daemon=True)
        self._mru_th.start()
        return self

    def _run(self) -> None:
        self.rt._mru, self.rt._drives = self.rx, self.bus
        self.summary = self.rt.run(self.duration_s)

    def _stream(self) -> None:
        time.sleep(self.mru_delay_s)
        self.t_mru0 = time.monotonic()
        stream_udp(self.schedule, *self.rx.address, t0=self.t_mru0, stop=self._stop_mru.is_set)

    def wait_state(self, state: str, timeout_s: float = 8.0) -> float:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if self.rt.sup.state.value == state:
                return time.monotonic()
            time.sleep(0.005)
        raise AssertionError(f"state {self.rt.sup.state.value}, expected {state} within {timeout_s} s")

    def join(self) -> dict:
        self._rt_th.join(self.duration_s + 30)
        self._stop_mru.set()
        self._mru_th.join(10)
        self.sd.stop()
        self.rx.close()
        return self.summary

    def recording(self):
        from helideck.io.recorder import open_recording

        return open_recording(self.cfg.record.folder)


def codes(rec) -> list[str]:
    return [e["code"] for e in rec.events]


def send_command(port: int, cmd: str, timeout_s: float = 2.0) -> dict:
    """An operator command to a runtime's control port; its answer."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(timeout_s)
        s.sendto(json.dumps({"cmd": cmd}).encode(), ("127.0.0.1", port))
        return json.loads(s.recv(4096).decode())


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class DelayProxy:
    """A TCP proxy on loopback that holds every response ``delay_s`` (a slow drive or network)."""

    def __init__(self, target: tuple[str, int], delay_s: float) -> None:
        self.target, self.delay_s = target, float(delay_s)
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(4)
        self.port = self.srv.getsockname()[1]
        self._stop = threading.Event()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        self.srv.settimeout(0.2)
        while not self._stop.is_set():
            try:
                c, _ = self.srv.accept()
            except OSError:
                continue
            u = socket.create_connection(self.target)
            threading.Thread(target=self._pipe, args=(c, u, 0.0), daemon=True).start()
            threading.Thread(target=self._pipe, args=(u, c, self.delay_s), daemon=True).start()

    def _pipe(self, a, b, delay) -> None:
        try:
            while not self._stop.is_set():
                data = a.recv(4096)
                if not data:
                    break
                if delay:
                    time.sleep(delay)
                b.sendall(data)
        except OSError:
            pass
        finally:
            for s in (a, b):
                try:
                    s.close()
                except OSError:
                    pass

    def close(self) -> None:
        self._stop.set()
        self.srv.close()


def out_of_range(window, roll_rad=math.radians(60.0)):
    def hook(samples):
        return [dataclasses.replace(s, roll_rad=roll_rad) if window[0] <= s.t_s < window[1] else s for s in samples]
    return hook


def leg_speeds(rec) -> np.ndarray:
    L = rec.channels["legs"]
    t = L["t"]
    P = np.column_stack([L["L1"], L["L2"], L["L3"]])
    return np.diff(P, axis=0) / np.diff(t)[:, None], t[1:]
