"""``helideck characterise``: run the thesis's sec. 5.6 actuator tests on a rig, fit, tune, save.

A :class:`Rig` applies a voltage sequence to one axis at a fixed period and records its position;
two implementations:

* :class:`SimulatedRig`: the voltage-driven LA23 model (:class:`helideck.dynamics.hbridge.HBridgeSim`)
  in-process, read through its Hall counter (0.1875 mm a count) plus seeded Gaussian noise;
* :class:`SerialRig`: a microcontroller over the ASCII protocol of :mod:`helideck.io.la23_ascii`
  (a real board, or its simulator on a pseudo-terminal), paced by the wall clock.

Every sample ``k`` the rig reads the position ``y[k]`` at ``t_k = k dt``, then applies ``u[k]`` for
``[t_k, t_k+1)``: the zero-order-hold convention of :func:`helideck.studies.characterise.simulate_tf`.

:func:`run_characterisation` runs the estimation test, a validation test (a seeded PRBS), the fit,
the PID tuning and a closed-loop step on the rig, and :func:`write_characterisation` saves:

* ``axis<N>_actuator.toml``: the actuator's parameters, a file ``actuator_from_mapping`` (and so a
  scenario's ``design.actuator``) reads unchanged; its ``source`` names the characterisation file;
* ``axis<N>_characterisation.toml``: one ``[characterisation]`` table (the test, the fitted transfer
  function with standard errors, the validation, the PID gains, the specs and what they achieve on
  the model and on the rig) and the raw samples of every test under ``[characterisation.data.*]``;
* ``axis<N>_characterisation.png``: response vs fit, validation, closed-loop step;
* ``axis<N>_characterisation.json``: the same numbers with the inputs and versions (provenance).

All files are written atomically (:mod:`helideck.io.atomic`). Layout documented in ``docs/characterise.md``.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from helideck.dynamics.actuators import ActuatorParams, actuator_from_mapping, load_actuator_preset
from helideck.errors import ConfigError, ParameterError, check_positive, check_range
from helideck.studies import characterise as ch

__all__ = [
    "RigRecord", "Rig", "SimulatedRig", "SerialRig", "CharacteriseSpec", "CharacterisationResult",
    "resolve_actuator", "run_characterisation", "characterisation_mapping", "write_characterisation",
    "load_characterisation", "characterisation_png",
]

_N_AXES = 3  # the 3-RPS prototype: actuators 1-3 (thesis Table 5.5)


# =============================================================================
# rigs
# =============================================================================
@dataclass(frozen=True)
class RigRecord:
    """One test on one axis.

    ``t_s`` nominal sample times from 0 [s], ``u_V`` the voltage applied over ``[t_k, t_k+1)``,
    ``y_m`` the position read at ``t_k`` [m], ``r_m`` the reference (closed loop, else ``None``),
    ``t_wall_s`` when each sample was actually taken (serial rig; the nominal times otherwise),
    ``comm_ok`` whether the read answered (a sample that did not repeats the last position).
    """

    axis: int
    rig: str
    dt_s: float
    t_s: np.ndarray
    u_V: np.ndarray
    y_m: np.ndarray
    r_m: np.ndarray | None = None
    t_wall_s: np.ndarray | None = None
    comm_ok: np.ndarray | None = None

    @property
    def timing_jitter_s(self) -> float:
        """Largest ``|t_wall - t_nominal|`` [s] (0 for the in-process rig)."""
        if self.t_wall_s is None:
            return 0.0
        return float(np.max(np.abs(self.t_wall_s - self.t_s)))

    @property
    def comm_loss(self) -> float:
        """Fraction of samples whose read failed."""
        return 0.0 if self.comm_ok is None else float(1.0 - np.mean(self.comm_ok))


@runtime_checkable
class Rig(Protocol):
    """What :func:`run_characterisation` needs from a test rig (axes numbered from 1)."""

    name: str
    n_axes: int
    supply_V: float

    def position_m(self, axis: int) -> float:
        """Current position of ``axis`` [m]."""

    def run(self, axis: int, dt_s: float, u_V: np.ndarray | None = None, *, r_m: np.ndarray | None = None,
            controller: ch.DiscretePID | None = None) -> RigRecord:
        """Open loop (``u_V``) or closed loop (``controller`` tracking ``r_m``) at period ``dt_s``."""

    def close(self) -> None:
        """Stop every motor and release the rig."""


def _check_axis(axis: int, n_axes: int) -> int:
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)) or not 1 <= axis <= n_axes:
        raise ParameterError("--axis", axis, f"an actuator number within 1..{n_axes}")
    return int(axis)


class _SampledRig:
    """The sample loop shared by the rigs: read, decide, apply, wait."""

    name = "rig"
    n_axes = _N_AXES
    supply_V = 24.0

    # -- to implement -------------------------------------------------------------------------
    def _begin(self, axis: int, dt_s: float) -> None:  # pragma: no cover - hooks
        pass

    def _read(self, axis: int) -> tuple[float, bool]:  # pragma: no cover
        raise NotImplementedError

    def _apply(self, axis: int, volts: float) -> None:  # pragma: no cover
        raise NotImplementedError

    def _wait(self, k: int, dt_s: float) -> float:  # pragma: no cover
        """Advance to sample ``k`` (0-based, ``t = k dt``); returns the time it was reached."""
        raise NotImplementedError

    def _end(self, axis: int) -> None:  # pragma: no cover
        pass

    # -- the loop -------------------------------------------------------------------------------
    def run(self, axis: int, dt_s: float, u_V=None, *, r_m=None, controller: ch.DiscretePID | None = None) -> RigRecord:
        ax = _check_axis(axis, self.n_axes)
        h = check_positive("dt_s", dt_s)
        closed = controller is not None
        if closed == (u_V is not None):
            raise ParameterError("u_V", "given" if u_V is not None else None, "given for an open-loop test, "
                                 "or a controller with r_m for a closed-loop one (not both)")
        seq = np.asarray(r_m if closed else u_V, float)
        if seq.ndim != 1 or seq.size < 2 or not np.all(np.isfinite(seq)):
            raise ParameterError("r_m" if closed else "u_V", seq.shape, "a finite 1-D array of >= 2 samples")
        if not closed and np.max(np.abs(seq)) > self.supply_V * (1 + 1e-9):
            raise ParameterError("u_V", float(np.max(np.abs(seq))), f"within +-{self.supply_V:g} V (the supply)")
        n = seq.size
        u = np.zeros(n)
        y = np.zeros(n)
        tw = np.zeros(n)
        ok = np.ones(n, bool)
        last = math.nan
        self._begin(ax, h)
        try:
            for k in range(n):
                tw[k] = self._wait(k, h)
                yk, okk = self._read(ax)
                if not okk or not math.isfinite(yk):
                    ok[k] = False
                    yk = last
                last = yk
                y[k] = yk
                if closed:
                    uk = controller.step(float(seq[k]), yk) if math.isfinite(yk) else 0.0
                else:
                    uk = float(seq[k])
                u[k] = uk
                self._apply(ax, uk)
            self._wait(n, h)
        finally:
            self._apply(ax, 0.0)
            self._end(ax)
        return RigRecord(ax, self.name, h, np.arange(n) * h, u, y, seq.copy() if closed else None, tw, ok)


class SimulatedRig(_SampledRig):
    """The voltage-driven LA23 model (:class:`~helideck.dynamics.hbridge.HBridgeSim`) as a test rig.

    Parameters
    ----------
    actuator : ActuatorParams
        Electric actuator with a stroke (default: the ``linak-la23`` preset).
    load_mass_kg : float
        Mass each rod carries [kg] (thesis Table 5.4: 3.08 kg per actuator of the wood platform).
    gravity_m_s2 : float
        Gravity along the legs [m/s^2].
    noise_m : float
        Standard deviation of Gaussian noise added to every reading [m] (seeded).
    seed : int
        Seed of that noise.
    hall : bool
        Read the Hall counter (quantised, 0.1875 mm a count) instead of the exact rod length.
    latency_s : float
        Each command takes effect this long after its sample (a serial link's latency) [s], < dt.
    n_axes : int
        Axes of the simulated board.
    """

    name = "sim"

    def __init__(self, actuator: ActuatorParams | None = None, *, load_mass_kg: float = 3.0,
                 gravity_m_s2: float = 9.80665, noise_m: float = 1e-5, seed: int = 1, hall: bool = True,
                 latency_s: float = 0.0, n_axes: int = _N_AXES) -> None:
        from helideck.dynamics.hbridge import HBridgeAxis, HBridgeSim

        act = actuator if actuator is not None else load_actuator_preset("linak-la23")
        self.axis_model = HBridgeAxis(act, load_mass_kg=load_mass_kg, gravity_m_s2=gravity_m_s2)
        self.actuator = act
        self.n_axes = int(n_axes)
        self.supply_V = act.supply_voltage_V
        self.noise_m = check_positive("noise_m", noise_m, strict=False)
        self.latency_s = check_positive("latency_s", latency_s, strict=False)
        self.hall = bool(hall)
        self._rng = np.random.default_rng(seed)
        self.sim = HBridgeSim([self.axis_model] * self.n_axes)
        self._v = np.zeros(self.n_axes)
        self._v_prev = np.zeros(self.n_axes)

    def position_m(self, axis: int) -> float:
        return self._read(_check_axis(axis, self.n_axes))[0]

    def _begin(self, axis: int, dt_s: float) -> None:
        if self.latency_s >= dt_s:
            raise ParameterError("latency_s", self.latency_s, f"< the sample period {dt_s:.6g} s")
        self._t = 0

    def _read(self, axis: int) -> tuple[float, bool]:
        i = axis - 1
        a = self.actuator
        if self.hall:
            y = a.length_min_m + float(self.sim.hall_counts[i]) / self.axis_model.hall_counts_per_m
        else:
            y = float(self.sim.positions[i])
        if self.noise_m > 0:
            y += float(self._rng.normal(0.0, self.noise_m))
        return y, True

    def _apply(self, axis: int, volts: float) -> None:
        self._v[axis - 1] = min(self.supply_V, max(-self.supply_V, volts))

    def _wait(self, k: int, dt_s: float) -> float:
        while self._t < k:  # advance the plant over [t_(k-1), t_k) with the held command
            if self.latency_s > 0:
                self.sim.step(self._v_prev, self.latency_s)
                self.sim.step(self._v, dt_s - self.latency_s)
            else:
                self.sim.step(self._v, dt_s)
            self._v_prev[:] = self._v
            self._t += 1
        return k * dt_s

    def _end(self, axis: int) -> None:
        self._v[:] = 0.0
        self._v_prev[:] = 0.0

    def close(self) -> None:
        self._v[:] = 0.0


class SerialRig(_SampledRig):
    """A microcontroller on a serial port (:class:`helideck.io.la23_ascii.AsciiDriveBus`), on the wall clock.

    Each period: query every axis (``Q``), compute, send the tested axis's voltage (``U``), sleep to
    the next tick (``time.perf_counter``). The board's watchdog is armed at ``watchdog_ms`` and the
    axes are enabled only while a test runs, so a stalled host stops the motors (the board's own
    safety function); the untested axes hold where they stand in the board's position loop. Two lines per period: at
    115200 baud about 10 ms, so keep ``--rate-hz`` <= 50 on a real board (a pseudo-terminal is not
    rate-limited).

    Parameters
    ----------
    port : str
        Serial device (``/dev/ttyUSB0``, or the path of a :class:`~helideck.io.la23_ascii.SimLa23`).
    origin_m : float
        Leg length at zero stroke [m]: positions are ``origin_m`` + the board's stroke.
    watchdog_ms : int
        Board watchdog [ms].
    bus : AsciiDriveBus, optional
        An already built bus (tests); else one is opened on ``port``.
    """

    name = "serial"

    def __init__(self, port: str, *, origin_m: float = 0.0, watchdog_ms: int = 250, supply_V: float = 24.0,
                 timeout_s: float = 0.05, bus=None) -> None:
        from helideck.io.la23_ascii import N_AXES, AsciiDriveBus

        self.port = str(port)
        self.n_axes = N_AXES
        self.supply_V = check_positive("supply_V", supply_V)
        self.watchdog_ms = int(watchdog_ms)
        self.bus = bus if bus is not None else AsciiDriveBus(self.port, timeout_s=timeout_s, origin_m=origin_m)
        self._closed = False
        self._t0 = time.perf_counter()
        if not self.bus.connect():
            self.bus.close()
            raise ConfigError("--port", self.port, "a serial port with an LA23 board that answers a query")
        try:
            _call_ok(self.bus.configure(self.watchdog_ms), f"W {self.watchdog_ms} (watchdog)", self.bus)
        except BaseException:
            self.close()
            raise

    def position_m(self, axis: int) -> float:
        y, ok = self._read(_check_axis(axis, self.n_axes))
        if not ok:
            raise ConfigError("--port", self.port, "a board that answers (no position read)")
        return y

    def _begin(self, axis: int, dt_s: float) -> None:
        # enabled only while a test runs: between tests (fit, tuning) no heartbeat is due
        _call_ok(self.bus.control(enable=True), "E 7 (enable)", self.bus)
        self._t0 = time.perf_counter()

    def _end(self, axis: int) -> None:
        self.bus.control(enable=False)

    def _read(self, axis: int) -> tuple[float, bool]:
        rows = self.bus.read()
        ok, st = rows[axis - 1]
        if not ok or st is None:
            return math.nan, False
        if st.fault:
            raise ConfigError("--port", self.port, "a board without faults",
                              detail=f"axis {axis} reports {st.fault_code}")
        return float(st.position_m), True

    def _apply(self, axis: int, volts: float) -> None:
        self.bus.voltage(axis - 1, float(min(self.supply_V, max(-self.supply_V, volts))))

    def _wait(self, k: int, dt_s: float) -> float:
        target = self._t0 + k * dt_s
        now = time.perf_counter()
        if target > now:
            time.sleep(target - now)
            now = time.perf_counter()
        return now - self._t0

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            for i in range(self.n_axes):
                self.bus.voltage(i, 0.0)
            self.bus.control(enable=False)
        finally:
            self.bus.close()


def _call_ok(result, what: str, bus=None) -> None:
    ok = all(result) if isinstance(result, (list, tuple)) else bool(result)
    if not ok:
        why = getattr(bus, "last_reply", None)
        raise ConfigError("--port", what, "a command the board accepts", detail=f"reply: {why}")


# =============================================================================
# the job
# =============================================================================
@dataclass(frozen=True)
class CharacteriseSpec:
    """Inputs of one characterisation (SI units; the CLI converts).

    ``test`` is the estimation signal kind; ``validation`` the kind of the second data set
    (a PRBS seeded ``seed + 1`` by default). ``n_poles, n_zeros`` default to the thesis's structure.
    ``closed_loop_s`` is the length of the closed-loop step on the rig (``None``: from the tuned
    settling time); ``return_to_start`` steps back afterwards.
    """

    axis: int = 1
    test: str = "pulse"
    amplitude_V: float = 12.0
    duration_s: float = 10.0
    rate_hz: float = 200.0
    seed: int = 1
    validation: str = "prbs"
    n_poles: int = 2
    n_zeros: int = 1
    delay: float | str = 0.0
    pid: ch.PIDSpec = field(default_factory=ch.PIDSpec)
    closed_loop: bool = True
    closed_loop_s: float | None = None
    return_to_start: bool = True
    stroke_margin_m: float = 0.010

    def __post_init__(self) -> None:
        if self.test not in ch.SIGNAL_KINDS:
            raise ParameterError("--test", self.test, "one of " + ", ".join(ch.SIGNAL_KINDS))
        if self.validation not in ch.SIGNAL_KINDS:
            raise ParameterError("validation", self.validation, "one of " + ", ".join(ch.SIGNAL_KINDS))
        check_positive("--amplitude-v", self.amplitude_V)
        check_range("--duration", self.duration_s, 0.5, 3600.0, "s")
        check_range("--rate-hz", self.rate_hz, 1.0, 5000.0, "Hz")
        if self.closed_loop_s is not None:
            check_range("closed_loop_s", self.closed_loop_s, 0.5, 3600.0, "s")
        check_positive("stroke_margin_m", self.stroke_margin_m, strict=False)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz

    def as_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        d = asdict(self)
        d["pid"] = asdict(self.pid)
        return d


@dataclass(frozen=True)
class CharacterisationResult:
    """Everything one run produced (the files are written by :func:`write_characterisation`)."""

    spec: CharacteriseSpec
    actuator: ActuatorParams
    rig: str
    estimation: RigRecord
    validation: RigRecord
    signal: ch.ExcitationSignal
    fit: ch.TFFit
    validation_fit: dict[str, float]
    tuning: ch.PIDTuning
    closed_loop: RigRecord | None
    closed_loop_metrics: dict[str, float] | None
    speed_per_volt_model: float | None
    comparison: Any  # Table or None
    elapsed_s: float

    def summary(self) -> dict[str, Any]:
        f = self.fit
        out = {
            "axis": self.spec.axis, "rig": self.rig, "actuator": self.actuator.name, "test": self.spec.test,
            "structure": f"{f.n_poles} poles, {f.n_zeros} zeros",
            "num": [float(v) for v in f.num], "den": [float(v) for v in f.den], "delay_s": f.delay_s,
            "fit_percent": f.fit_percent, "validation_fit_percent": self.validation_fit["fit_percent"],
            "velocity_gain_m_s_V": f.velocity_gain_m_s_V,
            "model_speed_per_volt_m_s_V": self.speed_per_volt_model,
            "datasheet_no_load_speed_per_volt_m_s_V": _datasheet_kv(self.actuator),
            "gains": self.tuning.gains.as_dict(),
            "achieved_model": self.tuning.summary(), "meets": self.tuning.meets,
        }
        if self.closed_loop_metrics is not None:
            out["achieved_rig"] = self.closed_loop_metrics
        return out


def _datasheet_kv(a: ActuatorParams) -> float | None:
    if a.no_load_speed_m_s is None:
        return None
    return a.no_load_speed_m_s / a.supply_voltage_V


def resolve_actuator(ref: str) -> ActuatorParams:
    """A shipped preset name (``linak-la23``) or the path of an actuator TOML."""
    p = Path(ref)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ConfigError("--actuator", ref, "a shipped preset name or an existing actuator TOML file")
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError("--actuator", ref, "a valid TOML file", detail=str(exc)) from None
        return actuator_from_mapping(data, origin=str(p))
    return load_actuator_preset(ref)


def _check_stroke(rig: Rig, axis: int, act: ActuatorParams, u: np.ndarray, dt: float, margin: float,
                  load_N: float) -> None:
    """Refuse a test whose open-loop excursion (steady speed x time) would leave the stroke."""
    if act.stroke_m is None or act.kind != 1:
        return
    y0 = rig.position_m(axis)
    # the no-load speed per volt bounds the speed at any voltage and load
    v = u * (act.no_load_speed_m_s / act.supply_voltage_V)
    path = y0 + np.cumsum(v) * dt
    lo, hi = act.length_min_m + margin, act.length_max_m - margin
    if path.max() > hi or path.min() < lo:
        worst = float(path.max() if path.max() > hi else path.min())
        raise ParameterError("--duration", f"{u.size * dt:g} s at {np.max(np.abs(u)):g} V",
                             f"a test that stays within the stroke [{lo:.4f}, {hi:.4f}] m",
                             detail=f"from {y0:.4f} m it would reach about {worst:.4f} m")


def run_characterisation(spec: CharacteriseSpec, rig: Rig, actuator: ActuatorParams, *,
                         progress: Callable[[str, float], None] | None = None, load_N: float = 0.0) -> CharacterisationResult:
    """Estimation test -> fit -> validation test -> PID tuning -> closed-loop step on the rig.

    ``progress(message, fraction)`` is called between the stages. ``load_N`` (the rod's weight) only
    sizes the stroke check and the model speed per volt reported beside the fit.
    """
    t_start = time.perf_counter()
    axis = _check_axis(spec.axis, rig.n_axes)
    say = progress or (lambda m, f: None)
    dt = spec.dt_s
    if spec.amplitude_V > rig.supply_V * (1 + 1e-9):
        raise ParameterError("--amplitude-v", spec.amplitude_V, f"<= the supply, {rig.supply_V:g} V")
    sig = ch.design_signal(spec.test, spec.amplitude_V, spec.duration_s, dt, seed=spec.seed)
    val = ch.design_signal(spec.validation, spec.amplitude_V, spec.duration_s, dt, seed=spec.seed + 1,
                           hold_s=max(dt, spec.duration_s / 40.0) if spec.validation == "prbs" else None)
    _check_stroke(rig, axis, actuator, sig.u_V, dt, spec.stroke_margin_m, load_N)
    say(f"axis {axis}: {spec.test} test, {spec.amplitude_V:g} V, {spec.duration_s:g} s at {spec.rate_hz:g} Hz", 0.05)
    est = rig.run(axis, dt, sig.u_V)
    say("fitting the transfer function", 0.3)
    fit = ch.fit_transfer_function(est.t_s, est.u_V, est.y_m, spec.n_poles, spec.n_zeros, spec.delay)
    _check_stroke(rig, axis, actuator, val.u_V, dt, spec.stroke_margin_m, load_N)
    say(f"validation test ({spec.validation}, seed {spec.seed + 1})", 0.4)
    vrec = rig.run(axis, dt, val.u_V)
    vfit = ch.validate_fit(fit, vrec.t_s, vrec.u_V, vrec.y_m)
    say("tuning the PID", 0.6)
    pspec = spec.pid if spec.pid.sample_time_s is not None else replace(spec.pid, sample_time_s=dt)
    if pspec.u_max_V > rig.supply_V * (1 + 1e-9):
        raise ParameterError("--u-max-v", pspec.u_max_V, f"<= the supply, {rig.supply_V:g} V")
    tuning = ch.tune_pid(fit.num, fit.den, pspec, fit.delay_s)
    cl_rec, cl_m = None, None
    if spec.closed_loop:
        r = pspec.step_m
        y0 = rig.position_m(axis)
        if actuator.stroke_m is not None and not (actuator.length_min_m + spec.stroke_margin_m <= y0 + r
                                                  <= actuator.length_max_m - spec.stroke_margin_m):
            raise ParameterError("--step-mm", r * 1e3, f"a step that stays within the stroke from {y0:.4f} m")
        ts = tuning.achieved.get("settling_time_s", math.nan)
        t_cl = spec.closed_loop_s if spec.closed_loop_s is not None else float(
            min(120.0, max(5.0, 2.5 * ts if math.isfinite(ts) else 20.0)))
        pre = 0.5
        n = int(round((pre + t_cl) / dt))
        ref = np.where(np.arange(n) * dt >= pre, y0 + r, y0)
        say(f"closed-loop {r * 1e3:g} mm step on the rig ({t_cl:.3g} s)", 0.7)
        pid = ch.DiscretePID(tuning.gains, dt, pspec.u_max_V)
        pid.reset(y0)
        cl_rec = rig.run(axis, dt, r_m=ref, controller=pid)
        k0 = int(round(pre / dt))
        cl_m = ch.step_metrics(cl_rec.t_s[k0:] - cl_rec.t_s[k0], cl_rec.y_m[k0:] - y0, cl_rec.u_V[k0:], r)
        cl_m["final_error_m"] = float(cl_rec.y_m[-1] - (y0 + r))
        if spec.return_to_start:
            say("back to the start", 0.9)
            back = np.full(int(round(t_cl / dt)), y0)
            pid2 = ch.DiscretePID(tuning.gains, dt, pspec.u_max_V)
            pid2.reset(rig.position_m(axis))  # a new step from where the first one ended
            rig.run(axis, dt, r_m=back, controller=pid2)
    kv_model = None
    if actuator.kind == 1:
        kv_model = 0.5 * (ch.steady_speed_per_volt(actuator, spec.amplitude_V, load_N)
                          + ch.steady_speed_per_volt(actuator, -spec.amplitude_V, load_N))
    comp = ch.table_5_5_comparison(fit, datasheet=actuator) if (fit.n_poles, fit.n_zeros) == ch.THESIS_STRUCTURE else None
    say("done", 1.0)
    return CharacterisationResult(spec=spec, actuator=actuator, rig=rig.name, estimation=est, validation=vrec,
                                  signal=sig, fit=fit, validation_fit=vfit, tuning=tuning, closed_loop=cl_rec,
                                  closed_loop_metrics=cl_m, speed_per_volt_model=kv_model, comparison=comp,
                                  elapsed_s=time.perf_counter() - t_start)


# =============================================================================
# files
# =============================================================================
def _clean(obj: Any) -> Any:
    """A TOML-able copy: numpy to Python, complex to [re, im], NaN/inf/None dropped from tables."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            c = _clean(v)
            if c is not None:
                out[str(k)] = c
        return out
    if isinstance(obj, (list, tuple, np.ndarray)):
        vals = [_clean(v) for v in (obj.tolist() if isinstance(obj, np.ndarray) else obj)]
        return [v if v is not None else float("nan") for v in vals]
    if isinstance(obj, (complex, np.complexfloating)):
        return [float(obj.real), float(obj.imag)]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def _record_table(rec: RigRecord) -> dict[str, Any]:
    d = {"dt_s": rec.dt_s, "n": int(rec.t_s.size), "rig": rec.rig, "axis": rec.axis,
         "u_V": [float(v) for v in rec.u_V], "y_m": [float(v) for v in rec.y_m]}
    if rec.r_m is not None:
        d["r_m"] = [float(v) for v in rec.r_m]
    if rec.t_wall_s is not None and rec.rig != "sim":
        d["t_wall_s"] = [float(v) for v in rec.t_wall_s]
        d["timing_jitter_s"] = rec.timing_jitter_s
    if rec.comm_ok is not None:
        d["comm_loss"] = rec.comm_loss
    return d


def characterisation_mapping(res: CharacterisationResult, actuator_file: str) -> dict[str, Any]:
    """The ``[characterisation]`` table written by :func:`write_characterisation`."""
    import datetime as _dt

    f = res.fit
    tun = res.tuning
    ach = {k: v for k, v in tun.achieved.items() if k not in ("t", "y", "u", "poles")}
    ach["closed_loop_poles_rad_s"] = [complex(p) for p in tun.achieved["poles"]]
    c: dict[str, Any] = {
        "schema": 1,
        "axis": res.spec.axis,
        "actuator": res.actuator.name,
        "actuator_file": actuator_file,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "rig": res.rig,
        "test": {"kind": res.signal.kind, "amplitude_V": res.signal.amplitude_V, "duration_s": res.signal.duration_s,
                 "dt_s": res.signal.dt_s, "seed": res.spec.seed, **res.signal.settings,
                 "validation": res.spec.validation, "validation_seed": res.spec.seed + 1},
        "transfer_function": {
            "form": "G(s) = num(s)/den(s) exp(-s delay_s), input volts, output metres, time in seconds",
            "n_poles": f.n_poles, "n_zeros": f.n_zeros, "num": list(f.num), "den": list(f.den),
            "delay_s": f.delay_s, "offset_m": f.offset_m,
            "params": {n: {"value": v, "stderr": s} for n, v, s in zip(f.names, f.values, f.stderr)},
            "fit_percent": f.fit_percent, "residual_rms_m": f.residual_rms_m,
            "validation_fit_percent": res.validation_fit["fit_percent"],
            "validation_residual_rms_m": res.validation_fit["residual_rms_m"],
            "velocity_gain_m_s_V": f.velocity_gain_m_s_V, "velocity_gain_stderr": f.velocity_gain_stderr,
            "model_speed_per_volt_m_s_V": res.speed_per_volt_model,
            "datasheet_no_load_speed_per_volt_m_s_V": _datasheet_kv(res.actuator),
            "poles_rad_s": [complex(p) for p in f.poles], "zeros_rad_s": [complex(z) for z in f.zeros],
        },
        "pid": {
            "form": "u = kp (b r - y) + ki/s (r - y) - kd s/(tf s + 1) y, volts, clamp +-u_max_V, "
                    "conditional-integration anti-windup",
            "kp_V_m": tun.gains.kp, "ki_V_m_s": tun.gains.ki, "kd_V_s_m": tun.gains.kd, "tf_s": tun.gains.tf_s,
            "setpoint_weight": tun.gains.b, "sample_time_s": res.spec.dt_s,
            "spec": {k: v for k, v in res.spec.as_dict()["pid"].items()},
            "achieved_model": ach,
            "meets": dict(tun.meets),
        },
    }
    if res.closed_loop_metrics is not None:
        c["pid"]["achieved_rig"] = dict(res.closed_loop_metrics)
    c["data"] = {"estimation": _record_table(res.estimation), "validation": _record_table(res.validation)}
    if res.closed_loop is not None:
        c["data"]["closed_loop"] = _record_table(res.closed_loop)
    return {"characterisation": _clean(c)}


def write_characterisation(res: CharacterisationResult, out_dir: str | Path) -> dict[str, Path]:
    """Write the actuator TOML, the characterisation TOML, the plot and the JSON report (atomically).

    Both TOML files are read back and validated (``actuator_from_mapping``, :func:`load_characterisation`)
    before this returns.
    """
    import tomli_w

    from helideck.io.atomic import write_bytes, write_text
    from helideck.io.design_export import actuator_to_mapping
    from helideck.io.provenance import provenance
    from helideck.io.report import to_jsonable

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = res.spec.axis
    stem = f"axis{n}"
    p_act = out / f"{stem}_actuator.toml"
    p_chr = out / f"{stem}_characterisation.toml"
    p_png = out / f"{stem}_characterisation.png"
    p_json = out / f"{stem}_characterisation.json"

    amap = actuator_to_mapping(res.actuator)
    amap["source"] = (amap.get("source", "") + f" | characterised on rig '{res.rig}', axis {n}: "
                      f"{p_chr.name} (transfer function, PID gains, raw tests)").strip(" |")
    header = (f"# Actuator {res.actuator.name}, axis {n}: parameters as used by helideck (actuator_from_mapping).\n"
              f"# Its characterisation (fitted transfer function, PID gains, specs, raw test data): {p_chr.name}\n")
    a_text = header + tomli_w.dumps(_clean(amap))
    actuator_from_mapping(tomllib.loads(a_text), origin=str(p_act))  # validates before writing

    cmap = characterisation_mapping(res, p_act.name)
    c_text = (f"# helideck characterise: axis {n} of actuator {res.actuator.name} (thesis sec. 5.6 procedure).\n"
              f"# The actuator's parameters: {p_act.name}. Layout: docs/characterise.md.\n") + tomli_w.dumps(cmap)
    _validate_characterisation(tomllib.loads(c_text), str(p_chr))

    write_text(p_act, a_text)
    write_text(p_chr, c_text)
    write_bytes(p_png, characterisation_png(res))
    report = {"summary": res.summary(), "characterisation": cmap["characterisation"],
              "files": {"actuator": p_act.name, "characterisation": p_chr.name, "plot": p_png.name},
              "elapsed_s": res.elapsed_s,
              "provenance": provenance({"spec": res.spec.as_dict(), "actuator": res.actuator.name, "rig": res.rig})}
    if res.comparison is not None:
        report["table_5_5_comparison"] = res.comparison.as_records()
    report["characterisation"] = {k: v for k, v in report["characterisation"].items() if k != "data"}
    write_text(p_json, json.dumps(to_jsonable(report), indent=1) + "\n")
    return {"actuator": p_act, "characterisation": p_chr, "plot": p_png, "report": p_json}


_REQUIRED = {"axis": int, "actuator_file": str, "transfer_function": dict, "pid": dict, "data": dict}


def _validate_characterisation(data: dict, origin: str) -> dict:
    c = data.get("characterisation")
    if not isinstance(c, dict):
        raise ConfigError("characterisation", None, "a [characterisation] table", detail=origin)
    for k, t in _REQUIRED.items():
        if not isinstance(c.get(k), t):
            raise ConfigError(f"characterisation.{k}", c.get(k), f"a {t.__name__}", detail=origin)
    tf = c["transfer_function"]
    for k in ("num", "den"):
        v = tf.get(k)
        if not (isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v)):
            raise ConfigError(f"characterisation.transfer_function.{k}", v, "a list of numbers", detail=origin)
    for k in ("kp_V_m", "ki_V_m_s", "kd_V_s_m", "tf_s", "setpoint_weight"):
        v = c["pid"].get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"characterisation.pid.{k}", v, "a finite number", detail=origin)
    return c


def load_characterisation(path: str | Path) -> tuple[dict, ch.PIDGains, tuple[np.ndarray, np.ndarray, float]]:
    """Read ``axis<N>_characterisation.toml``: the table, the PID gains, ``(num, den, delay_s)``.

    Raises
    ------
    ConfigError
        Missing or mistyped keys (names the key and the file).
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("characterisation file", str(p), "valid TOML", detail=str(exc)) from None
    c = _validate_characterisation(data, str(p))
    g = c["pid"]
    gains = ch.PIDGains(kp=float(g["kp_V_m"]), ki=float(g["ki_V_m_s"]), kd=float(g["kd_V_s_m"]),
                        tf_s=float(g["tf_s"]), b=float(g["setpoint_weight"]))
    tf = c["transfer_function"]
    return c, gains, (np.array(tf["num"], float), np.array(tf["den"], float), float(tf.get("delay_s", 0.0)))


def characterisation_png(res: CharacterisationResult) -> bytes:
    """Estimation data vs fit, validation data vs model, closed-loop step (rig and linear model)."""
    from helideck.io.plots import _plt, _png

    plt = _plt()
    n_pan = 3 if res.closed_loop is not None else 2
    fig, axs = plt.subplots(n_pan, 1, figsize=(9, 3.2 * n_pan), constrained_layout=True)
    f = res.fit
    for ax, rec, title, pct in ((axs[0], res.estimation, "estimation", f.fit_percent),
                                (axs[1], res.validation, "validation", res.validation_fit["fit_percent"])):
        ym = f.simulate(rec.u_V, rec.dt_s, with_offset=False)
        ym = ym + (f.offset_m if rec is res.estimation else res.validation_fit["offset_m"])
        ax.plot(rec.t_s, (rec.y_m - rec.y_m[0]) * 1e3, lw=0.9, label=f"measured ({rec.rig})")
        ax.plot(rec.t_s, (ym - rec.y_m[0]) * 1e3, "--", lw=1.0, label=f"model, fit {pct:.1f} %")
        ax.set_ylabel("displacement [mm]")
        tw = ax.twinx()
        tw.plot(rec.t_s, rec.u_V, color="0.6", lw=0.6)
        tw.set_ylabel("voltage [V]", color="0.4")
        ax.set_title(f"axis {rec.axis}: {title} test", fontsize=10)
        ax.legend(fontsize=8, loc="upper left")
        ax.grid(alpha=0.3)
    if res.closed_loop is not None:
        ax = axs[2]
        rec = res.closed_loop
        y0 = rec.r_m[0]
        ax.plot(rec.t_s, (rec.r_m - y0) * 1e3, "k:", lw=0.8, label="reference")
        ax.plot(rec.t_s, (rec.y_m - y0) * 1e3, lw=1.0, label="rig, closed loop")
        a = res.tuning.achieved
        k0 = int(np.argmax(rec.r_m != y0))
        if a["t"].size:
            ax.plot(a["t"] + rec.t_s[k0], a["y"] * 1e3, "--", lw=1.0, label="fitted model (linear)")
        ax.set_xlim(0, rec.t_s[-1])
        ax.set_ylabel("displacement [mm]")
        ax.set_xlabel("t [s]")
        tw = ax.twinx()
        tw.plot(rec.t_s, rec.u_V, color="0.6", lw=0.6)
        tw.set_ylabel("voltage [V]", color="0.4")
        g = res.tuning.gains
        ax.set_title(f"PID kp {g.kp:.4g} V/m, ki {g.ki:.4g} V/(m s), kd {g.kd:.4g} V s/m, b {g.b:.3g}", fontsize=10)
        ax.legend(fontsize=8, loc="lower right")
        ax.grid(alpha=0.3)
    else:
        axs[-1].set_xlabel("t [s]")
    return _png(fig)
