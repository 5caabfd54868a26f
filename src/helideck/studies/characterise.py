"""Actuator characterisation (thesis sec. 5.6): test signals, a transfer-function fit, PID tuning.

The thesis drove each LINAK LA23 with a voltage pulse, recorded the displacement, fitted
``G(s) = (b1 s + b0) / (s^2 + a1 s + a0)`` [m per V] with MATLAB's System Identification
Toolbox and tuned a PID with PID Tuner for a 30 mm step (Table 5.5, ``helideck.studies.lab_tf``).
This module is the pure numerical half of that workflow (no I/O; ``helideck.io.characterise_job``
runs a test on a rig and saves the result):

* :func:`design_signal`: pulse (doublet), step and random-binary (PRBS) voltage sequences, seeded;
* :func:`simulate_tf`: the exact zero-order-hold response of a continuous transfer function with a
  (fractional) input delay, vectorised through ``scipy.signal.lfilter``;
* :func:`fit_transfer_function`: an output-error fit of a continuous transfer function of any
  order, with parameter standard errors and MATLAB ``compare``'s fit percentage;
* :func:`tune_pid`: a 2-DOF PID with derivative filter tuned to a phase margin at a crossover,
  choosing the crossover and the set-point weight that settle fastest within the overshoot and
  voltage limits; :func:`pid_report` measures what a set of gains achieves;
* :class:`DiscretePID`: the sampled controller (anti-windup, voltage clamp) a rig runs;
* :func:`steady_speed_per_volt` and :func:`table_5_5_comparison`: the physical reading of a fit
  against the actuator parameters and against Table 5.5.

Units: SI, time in s, voltage in V, displacement in m; angles in degrees only in the reported
margins (``*_deg`` keys).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize, signal

from helideck.dynamics.actuators import ELECTRIC, ActuatorParams
from helideck.errors import ConvergenceError, ParameterError, check_finite, check_positive
from helideck.studies import lab_tf
from helideck.studies.table import Table

__all__ = [
    "SIGNAL_KINDS", "ExcitationSignal", "design_signal",
    "zoh_filter", "simulate_tf", "fit_percent", "TFFit", "fit_transfer_function", "validate_fit",
    "PIDSpec", "PIDGains", "PIDTuning", "pid_loop", "pid_report", "tune_pid", "DiscretePID", "step_metrics",
    "steady_speed_per_volt", "table_5_5_comparison", "THESIS_STRUCTURE",
]

SIGNAL_KINDS = ("pulse", "step", "prbs")
#: (n_poles, n_zeros) of Table 5.5: (b1 s + b0) / (s^2 + a1 s + a0)
THESIS_STRUCTURE = (2, 1)


# =============================================================================
# test signals
# =============================================================================
@dataclass(frozen=True)
class ExcitationSignal:
    """A sampled voltage sequence applied with a zero-order hold.

    Attributes
    ----------
    kind : str
        ``"pulse"``, ``"step"`` or ``"prbs"``.
    dt_s : float
        Sample period [s]; ``u_V[k]`` is held over ``[k dt, (k + 1) dt)``.
    u_V : ndarray (N,)
        Voltage [V].
    amplitude_V : float
        Largest ``|u|`` [V].
    seed : int or None
        Seed of the random sequence (``prbs``), ``None`` for deterministic kinds.
    settings : dict
        The timing that made it (``pre_s``, ``pulse_s``, ``rest_s``, ``hold_s``).
    """

    kind: str
    dt_s: float
    u_V: np.ndarray
    amplitude_V: float
    seed: int | None = None
    settings: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.u_V.size)

    @property
    def t_s(self) -> np.ndarray:
        """Sample times [s], from 0."""
        return np.arange(self.u_V.size) * self.dt_s

    @property
    def duration_s(self) -> float:
        return self.u_V.size * self.dt_s


def design_signal(kind: str = "pulse", amplitude_V: float = 12.0, duration_s: float = 10.0, dt_s: float = 0.005,
                  *, seed: int = 1, pre_s: float = 0.5, pulse_s: float | None = None, rest_s: float | None = None,
                  hold_s: float | None = None) -> ExcitationSignal:
    """A voltage test sequence.

    Parameters
    ----------
    kind : {"pulse", "step", "prbs"}
        ``pulse``: after ``pre_s`` at rest, doublets ``+A`` for ``pulse_s``, 0 for ``rest_s``,
        ``-A`` for ``pulse_s``, 0 for ``rest_s``, repeated while they fit (the actuator comes back
        to where it started; the thesis sent one pulse). ``step``: ``+A`` from ``pre_s`` to the end.
        ``prbs``: a seeded random binary sequence ``+-A`` switching on a clock of ``hold_s``.
    amplitude_V : float
        ``A`` [V], > 0.
    duration_s, dt_s : float
        Length and sample period [s].
    seed : int
        Seed of the ``prbs`` sequence (ignored by the deterministic kinds).
    pre_s : float
        Rest before the first edge [s] (the fit's offset is estimated there).
    pulse_s, rest_s : float, optional
        Pulse width and rest [s]; default ``(duration - pre) / 3`` and half of it: one doublet
        (long pulses: a 0.19 mm Hall count is a smaller fraction of the displacement).
    hold_s : float, optional
        PRBS clock [s]; default ``max(dt, duration / 200)``.

    Raises
    ------
    ParameterError
        Unknown kind, non-positive amplitude or times, a pulse that does not fit the duration.
    """
    if kind not in SIGNAL_KINDS:
        raise ParameterError("kind", kind, "one of " + ", ".join(SIGNAL_KINDS))
    a = check_positive("amplitude_V", amplitude_V)
    h = check_positive("dt_s", dt_s)
    d = check_positive("duration_s", duration_s)
    pre = check_positive("pre_s", pre_s, strict=False)
    n = int(round(d / h))
    if n < 20:
        raise ParameterError("duration_s", d, f">= 20 samples of dt_s = {h:.6g} s")
    if pre >= d:
        raise ParameterError("pre_s", pre, f"< duration_s = {d:.6g} s")
    t = np.arange(n) * h
    u = np.zeros(n)
    settings: dict[str, float] = {"pre_s": pre}
    k0 = int(round(pre / h))
    if kind == "step":
        u[k0:] = a
    elif kind == "pulse":
        w = (d - pre) / 3.0 if pulse_s is None else check_positive("pulse_s", pulse_s)
        r = 0.5 * w if rest_s is None else check_positive("rest_s", rest_s, strict=False)
        if pre + w > d + 1e-12:
            raise ParameterError("pulse_s", w, f"<= duration_s - pre_s = {d - pre:.6g} s")
        eps = 1e-9 * h
        t0, level = pre, a
        while t0 + w <= d + eps:  # a few segments, not samples
            u[(t >= t0 - eps) & (t < t0 + w - eps)] = level
            t0 += w + r
            level = -level
        settings.update(pulse_s=w, rest_s=r)
    else:
        hold = max(h, d / 200.0) if hold_s is None else check_positive("hold_s", hold_s)
        m = max(1, int(round(hold / h)))
        rng = np.random.default_rng(seed)
        n_clk = -(-(n - k0) // m)
        levels = np.where(rng.integers(0, 2, n_clk) == 1, a, -a)
        u[k0:] = np.repeat(levels, m)[: n - k0]
        settings.update(hold_s=m * h)
    return ExcitationSignal(kind, h, u, a, seed if kind == "prbs" else None, settings)


# =============================================================================
# exact sampled response of a continuous transfer function
# =============================================================================
def _monic(num, den) -> tuple[np.ndarray, np.ndarray]:
    b = np.atleast_1d(np.asarray(num, float))
    a = np.atleast_1d(np.asarray(den, float))
    a = np.trim_zeros(a, "f")
    if a.size == 0 or not np.all(np.isfinite(a)) or not np.all(np.isfinite(b)):
        raise ParameterError("den", list(a), "finite coefficients, leading one nonzero")
    b = np.trim_zeros(b, "f") if np.any(b) else np.zeros(1)
    if b.size > a.size:
        raise ParameterError("num", list(b), f"degree <= {a.size - 1} (a proper transfer function)")
    return b / a[0], a / a[0]


def _expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: scaling and squaring with a [6/6] Pade approximant.

    Hand-written because ``scipy.linalg.expm`` costs ~0.5 ms per call on 3x3 matrices and the fit's
    start-up evaluates thousands of them; with ``||M / 2^s||_1 <= 1/2`` the [6/6] truncation error
    is below 1e-18 (Higham, SIAM J. Matrix Anal. Appl. 26, 2005), so the result matches ``expm`` to
    rounding (tested).
    """
    nrm = float(np.max(np.sum(np.abs(M), axis=0))) if M.size else 0.0
    sq = max(0, int(math.ceil(math.log2(nrm / 0.5)))) if nrm > 0.5 else 0
    X = M / (2.0 ** sq)
    c = (1.0, 1 / 2, 5 / 44, 1 / 66, 1 / 792, 1 / 15840, 1 / 665280)  # [6/6] Pade coefficients
    eye = np.eye(M.shape[0])
    X2 = X @ X
    X4 = X2 @ X2
    X6 = X4 @ X2
    U = X @ (c[1] * eye + c[3] * X2 + c[5] * X4)
    V = c[0] * eye + c[2] * X2 + c[4] * X4 + c[6] * X6
    E = np.linalg.solve(V - U, V + U)
    for _ in range(sq):
        E = E @ E
    return E


def _expm_block(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """``e^{A T}`` and ``int_0^T e^{A s} ds B`` from one exponential (Van Loan)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * T
    M[:n, n:] = B * T
    E = _expm(M)
    return E[:n, :n], E[:n, n:]


@dataclass(frozen=True)
class _ZOH:
    """The sampled state equation of a monic denominator in controllable form (shared by numerators)."""

    Phi: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    ad: np.ndarray
    k: int
    frac: bool


def _zoh_parts(a: np.ndarray, h: float, tau: float) -> _ZOH:
    n = a.size - 1
    k = int(math.floor(tau / h + 1e-9))
    frac = tau - k * h
    if frac < 1e-9 * h:
        frac = 0.0
    # controllable canonical form of 1/a(s): x' = A x + e1 u, y = C x with C the numerator coefficients
    A = np.zeros((n, n))
    A[0, :] = -a[1:]
    A[1:, :-1] += np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    Phi, G = _expm_block(A, B, h)
    if frac == 0.0:
        G0, G1 = G, np.zeros_like(G)
    else:
        Pa, Ga = _expm_block(A, B, h - frac)
        _, Gb = _expm_block(A, B, frac)
        G0, G1 = Ga, Pa @ Gb
    return _ZOH(Phi, G0, G1, np.poly(Phi), k, frac > 0.0)


def _zoh_num(z: _ZOH, b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Numerator in ``z^-1`` for ``b(s)/a(s)`` on the sampled state equation ``z``."""
    n = a.size - 1
    bb = np.concatenate([np.zeros(n + 1 - b.size), b])
    dd = bb[0]  # feedthrough of a biproper model
    C = (bb[1:] - dd * a[1:])[None, :]
    # C adj(zI - Phi) G = poly(Phi - G C) - poly(Phi)  (SISO); coefficients of z^n..z^0 = z^0..z^-n
    bd = np.zeros(n + 2)
    bd[: n + 1] += np.poly(z.Phi - z.G0 @ C) - z.ad
    if z.frac:
        bd[1:] += np.poly(z.Phi - z.G1 @ C) - z.ad
    if dd != 0.0:
        j = 1 if z.frac else 0
        bd[j: j + n + 1] += dd * z.ad
    return np.concatenate([np.zeros(z.k), bd])


def zoh_filter(num, den, dt_s: float, delay_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients ``(b, a)`` in powers of ``z^-1`` of ``num/den`` sampled with a zero-order hold.

    The input is held over each period and delayed by ``delay_s = k dt + tau'`` (``0 <= tau' < dt``):
    ``x[n+1] = Phi x[n] + G0 u[n-k] + G1 u[n-k-1]`` with ``G0 = int_0^{dt-tau'} e^{As} ds B`` and
    ``G1 = e^{A(dt-tau')} int_0^{tau'} e^{As} ds B`` (Astrom & Wittenmark, *Computer-Controlled
    Systems*, sec. 2.3). Hand-written because ``scipy.signal.cont2discrete`` has no fractional delay.
    """
    h = check_positive("dt_s", dt_s)
    tau = check_positive("delay_s", delay_s, strict=False)
    b, a = _monic(num, den)
    if a.size == 1:
        k = int(math.floor(tau / h + 1e-9))
        k += 1 if tau - k * h >= 1e-9 * h else 0
        return np.concatenate([np.zeros(k), [b[-1]]]), np.ones(1)
    z = _zoh_parts(a, h, tau)
    return _zoh_num(z, b, a), z.ad


def simulate_tf(num, den, u, dt_s: float, delay_s: float = 0.0) -> np.ndarray:
    """Response of ``num/den`` from rest to the zero-order-held input ``u`` sampled at ``dt_s``.

    Exact at the sample instants (the input is piecewise constant, as a DAQ or PWM bridge applies
    it); vectorised through ``scipy.signal.lfilter``. ``y[k]`` is the output at ``t = k dt``.
    """
    x = np.asarray(u, float)
    if x.ndim != 1:
        raise ParameterError("u", x.shape, "a 1-D array")
    bd, ad = zoh_filter(num, den, dt_s, delay_s)
    return signal.lfilter(bd, ad, x)


def fit_percent(y, y_model) -> float:
    """MATLAB ``compare``'s fit: ``100 (1 - ||y - y_model|| / ||y - mean(y)||)`` [%]."""
    y = np.asarray(y, float)
    e = np.linalg.norm(y - np.asarray(y_model, float))
    d = np.linalg.norm(y - y.mean())
    return float(100.0 * (1.0 - e / d)) if d > 0 else math.nan


# =============================================================================
# transfer-function fit
# =============================================================================
@dataclass(frozen=True)
class TFFit:
    """A fitted continuous transfer function ``num(s)/den(s) e^{-s delay}`` [m per V].

    Attributes
    ----------
    num, den : ndarray
        Coefficients, highest power first; ``den`` monic.
    delay_s : float
        Input delay [s].
    offset_m : float
        Output at rest before the test (the fitted initial position) [m].
    names, values, stderr : tuple, ndarray, ndarray
        Every estimated parameter (``b1, b0, a1, a0`` for the thesis structure, then ``delay_s``
        if it was fitted, and ``offset_m``), its value and its standard error from the Jacobian
        (``sigma^2 (J^T J)^-1``; white-residual assumption, so optimistic for coloured residuals).
    fit_percent : float
        MATLAB ``compare``'s fit on the estimation data [%].
    residual_rms_m : float
        RMS of ``y - y_model`` [m].
    dt_s : float
        Sample period of the data [s].
    n_samples, nfev : int
        Data length; model evaluations of the optimiser.
    """

    num: np.ndarray
    den: np.ndarray
    delay_s: float
    offset_m: float
    names: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    fit_percent: float
    residual_rms_m: float
    dt_s: float
    n_samples: int
    nfev: int = 0
    message: str = ""
    cov: np.ndarray | None = None

    @property
    def n_poles(self) -> int:
        return int(self.den.size - 1)

    @property
    def n_zeros(self) -> int:
        return int(self.num.size - 1)

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    @property
    def zeros(self) -> np.ndarray:
        return np.roots(self.num) if self.num.size > 1 else np.zeros(0)

    @property
    def velocity_gain_m_s_V(self) -> float:
        """``b0 / a1``: the slope of the ramp a unit voltage step settles to when ``a0 ~ 0`` [m/s per V]."""
        if self.den.size < 2 or self.den[-2] == 0.0:
            return math.nan
        return float(self.num[-1] / self.den[-2])

    @property
    def velocity_gain_stderr(self) -> float:
        """Standard error of ``b0 / a1`` from the parameter covariance (delta method) [m/s per V].

        ``b0`` and ``a1`` are strongly correlated when the fast pole is poorly resolved (Hall
        quantisation); their ratio is still sharp, so this is much smaller than their own errors suggest.
        """
        if self.cov is None or "b0" not in self.names or "a1" not in self.names:
            return math.nan
        i, j = self.names.index("b0"), self.names.index("a1")
        b0, a1 = self.values[i], self.values[j]
        g = np.array([1.0 / a1, -b0 / a1 ** 2])
        c = self.cov[np.ix_([i, j], [i, j])]
        return float(math.sqrt(max(0.0, g @ c @ g)))

    def param(self, name: str) -> tuple[float, float]:
        """``(value, standard error)`` of one parameter by name."""
        if name not in self.names:
            raise ParameterError("name", name, "one of " + ", ".join(self.names))
        i = self.names.index(name)
        return float(self.values[i]), float(self.stderr[i])

    def simulate(self, u, dt_s: float | None = None, *, with_offset: bool = True) -> np.ndarray:
        """Model output for the zero-order-held input ``u`` [m] (from rest, plus the offset)."""
        h = self.dt_s if dt_s is None else dt_s
        y = simulate_tf(self.num, self.den, u, h, self.delay_s)
        return y + self.offset_m if with_offset else y

    def as_dict(self) -> dict[str, Any]:
        return {
            "num": [float(v) for v in self.num], "den": [float(v) for v in self.den],
            "delay_s": self.delay_s, "offset_m": self.offset_m,
            "params": {n: {"value": float(v), "stderr": float(s)}
                       for n, v, s in zip(self.names, self.values, self.stderr)},
            "fit_percent": self.fit_percent, "residual_rms_m": self.residual_rms_m,
            "velocity_gain_m_s_V": self.velocity_gain_m_s_V, "velocity_gain_stderr": self.velocity_gain_stderr,
            "poles_rad_s": [complex(p) for p in self.poles], "zeros_rad_s": [complex(z) for z in self.zeros],
            "dt_s": self.dt_s, "n_samples": self.n_samples, "nfev": self.nfev,
        }


def _check_data(t, u, y) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    for name, a in (("t", t), ("u", u), ("y", y)):
        if a.ndim != 1:
            raise ParameterError(name, a.shape, "a 1-D array")
        if not np.all(np.isfinite(a)):
            raise ParameterError(name, "non-finite samples", "finite everywhere")
    if not (t.size == u.size == y.size):
        raise ParameterError("u, y", (u.size, y.size), f"the length of t = {t.size}")
    if t.size < 20:
        raise ParameterError("t", t.size, ">= 20 samples")
    d = np.diff(t)
    h = float(np.median(d))
    if not h > 0 or np.max(np.abs(d - h)) > 1e-6 * h + 1e-12:
        raise ParameterError("t", f"steps {d.min():.6g}..{d.max():.6g} s", "uniformly sampled (resample first)")
    if not np.any(u != 0.0):
        raise ParameterError("u", "all zero", "an exciting input (not all zero)")
    return t, u, y, h


def _names(n: int, m: int) -> list[str]:
    return [f"b{k}" for k in range(m, -1, -1)] + [f"a{k}" for k in range(n - 1, -1, -1)]


def fit_transfer_function(t, u, y, n_poles: int = 2, n_zeros: int = 1, delay: float | str = 0.0, *,
                          max_delay_s: float | None = None, fit_offset: bool = True) -> TFFit:
    """Fit ``(b_m s^m + ... + b_0) / (s^n + a_{n-1} s^{n-1} + ... + a_0)`` to a sampled test.

    Output-error least squares (MATLAB ``tfest``'s default criterion): minimise
    ``sum (y - y_model(theta))^2`` with ``y_model`` the exact zero-order-hold response
    (:func:`simulate_tf`) of the continuous model from rest, plus a fitted offset. Output error,
    unlike an equation-error (ARX) fit, is unbiased under white measurement noise (ARX's regressors
    carry the noise), and the continuous parameterisation is the thesis's: no ``d2c`` step, whose
    logarithm is ill-conditioned at high sample rates.

    Start: variable projection on a grid of denominators ``(s + p)^n``, ``s (s + p)^{n-1}`` and, for
    ``n >= 2``, ``(s^2 + 2 zeta p s + p^2)(s + p)^{n-2}`` with ``zeta`` 0.2 and 0.5 (for a fixed
    denominator the output is linear in the numerator and the offset: linear least squares). The
    best grid point starts ``scipy.optimize.least_squares`` (trust-region reflective, 3-point
    Jacobian) on all parameters, in coordinates normalised by the time scale ``1/p`` and the data's
    scales; standard errors are ``sqrt(diag(s^2 (J^T J)^-1))`` at the optimum.

    Parameters
    ----------
    t, u, y : array (N,)
        Uniform sample times [s], the applied (held) voltage [V], the measured position [m].
    n_poles, n_zeros : int
        Model order, ``1 <= n_poles <= 5``, ``0 <= n_zeros <= n_poles``.
    delay : float or "fit"
        Fixed input delay [s] (default 0, as ``tfest``), or ``"fit"`` to estimate it in
        ``[0, max_delay_s]`` (default a tenth of the record).
    fit_offset : bool
        Estimate the initial output; else it is ``y[0]``.

    Raises
    ------
    ParameterError
        Bad data or orders. :class:`~helideck.errors.ConvergenceError` if the optimiser fails.
    """
    t, u, y, h = _check_data(t, u, y)
    if isinstance(n_poles, bool) or not isinstance(n_poles, (int, np.integer)) or not 1 <= n_poles <= 5:
        raise ParameterError("n_poles", n_poles, "an integer within [1, 5]")
    if isinstance(n_zeros, bool) or not isinstance(n_zeros, (int, np.integer)) or not 0 <= n_zeros <= n_poles:
        raise ParameterError("n_zeros", n_zeros, f"an integer within [0, n_poles = {n_poles}]")
    n, m = int(n_poles), int(n_zeros)
    N = t.size
    dur = N * h
    fit_delay = isinstance(delay, str)
    if fit_delay:
        if delay != "fit":
            raise ParameterError("delay", delay, "a delay in s (>= 0) or 'fit'")
        dmax = dur / 10.0 if max_delay_s is None else check_positive("max_delay_s", max_delay_s)
        delays0 = np.unique(np.concatenate([[0.0], np.minimum(dmax, h * np.array([0.5, 1, 2, 4, 8, 16, 32]))]))
    else:
        d0 = check_positive("delay", delay, strict=False)
        dmax = d0
        delays0 = np.array([d0])
    n_par = (m + 1) + n + (1 if fit_offset else 0) + (1 if fit_delay else 0)
    if N < 5 * n_par:
        raise ParameterError("t", N, f">= {5 * n_par} samples for {n_par} parameters")

    su = float(np.max(np.abs(u)))
    yref = float(y[0])
    sy = float(np.std(y - yref))
    if not sy > 0:
        sy = 1.0
    un = u / su
    yn = (y - yref) / sy

    # -- 1. variable projection on a grid of denominators ---------------------------------------
    p_grid = np.logspace(math.log10(0.5 / dur), math.log10(0.5 * math.pi / h), 32)
    shapes = [(0, None), (1, None)] + ([(0, 0.2), (0, 0.5)] if n >= 2 else [])  # (integrators, zeta of a pair)
    best = (math.inf, None, None, 0.0)
    for d in delays0:
        for p in p_grid:
            for n_int, zeta in shapes:
                den = np.poly(np.zeros(n_int)) if n_int else np.ones(1)
                left = n - n_int
                if zeta is not None:
                    den = np.polymul(den, [1.0, 2.0 * zeta * p, p * p])
                    left -= 2
                den = np.polymul(den, np.poly(-p * np.ones(left))) if left > 0 else den
                zp = _zoh_parts(den, h, d)
                cols = [signal.lfilter(_zoh_num(zp, np.eye(1, k + 1).ravel(), den), zp.ad, un)
                        for k in range(m, -1, -1)]
                if fit_offset:
                    cols.append(np.ones(N))
                X = np.column_stack(cols)
                if not np.all(np.isfinite(X)):
                    continue
                coef, *_ = np.linalg.lstsq(X, yn, rcond=None)
                ssr = float(np.sum((yn - X @ coef) ** 2))
                if ssr < best[0]:
                    best = (ssr, den, coef, d)
    _, den0, coef0, d0 = best
    if den0 is None:
        raise ConvergenceError("transfer-function fit: no start found (the data could not be simulated)")

    # -- 2. nonlinear least squares on every parameter, normalised coordinates -------------------
    # time scale T: the grid's pole (or the record length for a pure integrator start)
    roots = np.abs(np.roots(den0))
    T = 1.0 / float(roots[roots > 0].max()) if np.any(roots > 0) else dur
    sb = np.array([T ** (n - k) for k in range(m, -1, -1)])  # b_k' = b_k T^(n-k) su / sy
    sa = np.array([T ** (n - k) for k in range(n - 1, -1, -1)])  # a_k' = a_k T^(n-k)
    x0 = np.concatenate([coef0[: m + 1] * sb, den0[1:] * sa])
    if fit_offset:
        x0 = np.append(x0, coef0[-1])
    if fit_delay:
        x0 = np.append(x0, d0 / T)
    hn = h / T

    def unpack(x):
        bn = x[: m + 1]
        an = np.concatenate([[1.0], x[m + 1: m + 1 + n]])
        j = m + 1 + n
        off = x[j] if fit_offset else 0.0
        j += 1 if fit_offset else 0
        dl = x[j] if fit_delay else (dmax / T)
        return bn, an, off, dl

    def resid(x):
        bn, an, off, dl = unpack(x)
        try:
            yy = simulate_tf(bn, an, un, hn, max(0.0, dl))
        except (ParameterError, ValueError, np.linalg.LinAlgError):
            return np.full(N, 1e6)
        r = yn - yy - off
        if not np.all(np.isfinite(r)):
            return np.full(N, 1e6)
        return np.clip(r, -1e6, 1e6)

    lo = np.full(x0.size, -np.inf)
    hi = np.full(x0.size, np.inf)
    if fit_delay:
        lo[-1], hi[-1] = 0.0, dmax / T
        x0[-1] = min(max(x0[-1], 0.0), dmax / T)
    res = optimize.least_squares(resid, x0, bounds=(lo, hi), jac="3-point", x_scale="jac",
                                 xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=400 * x0.size)
    if res.status <= 0 and res.cost >= 0.5 * best[0]:
        raise ConvergenceError(f"transfer-function fit did not converge: {res.message}", res.nfev, float(res.cost))
    x = res.x
    J = res.jac
    dof = max(1, N - x.size)
    s2 = 2.0 * float(res.cost) / dof
    cov_n = s2 * np.linalg.pinv(J.T @ J)
    se_n = np.sqrt(np.clip(np.diag(cov_n), 0.0, None))

    # back to physical units: b_k = b_k' sy / (su T^(n-k)), a_k = a_k' / T^(n-k), offset, delay
    scale = np.concatenate([sy / (su * sb), 1.0 / sa])
    names = _names(n, m)
    if fit_delay:
        names.append("delay_s")
    if fit_offset:
        names.append("offset_m")
    vals = list(x[: m + 1 + n] * scale)
    ses = list(se_n[: m + 1 + n] * scale)
    j = m + 1 + n
    jd = j + (1 if fit_offset else 0)
    if fit_delay:
        vals.append(x[jd] * T)
        ses.append(se_n[jd] * T)
    if fit_offset:
        vals.append(yref + x[j] * sy)
        ses.append(se_n[j] * sy)
    # covariance in physical units, in the order of ``names``: a diagonal rescaling of the normalised one
    perm = list(range(m + 1 + n)) + ([jd] if fit_delay else []) + ([j] if fit_offset else [])
    dscale = np.concatenate([scale, [T] if fit_delay else [], [sy] if fit_offset else []])
    cov = cov_n[np.ix_(perm, perm)] * np.outer(dscale, dscale)
    num = np.array(vals[: m + 1])
    den = np.concatenate([[1.0], vals[m + 1: m + 1 + n]])
    delay_s = float(x[jd] * T) if fit_delay else float(dmax)
    offset = float(yref + x[j] * sy) if fit_offset else yref
    y_model = simulate_tf(num, den, u, h, delay_s) + offset
    return TFFit(num=num, den=den, delay_s=delay_s, offset_m=offset, names=tuple(names),
                 values=np.array(vals), stderr=np.array(ses), fit_percent=fit_percent(y, y_model),
                 residual_rms_m=float(np.sqrt(np.mean((y - y_model) ** 2))), dt_s=h, n_samples=N,
                 nfev=int(res.nfev), message=str(res.message), cov=cov)


def validate_fit(fit: TFFit, t, u, y) -> dict[str, float]:
    """The fit on a second data set (cross-validation, as MATLAB ``compare`` on validation data).

    The model runs from rest on ``u``; its offset is re-estimated as the mean residual (the
    actuator starts wherever the previous test left it). Returns ``fit_percent`` and
    ``residual_rms_m``.
    """
    t, u, y, h = _check_data(t, u, y)  # any rate: the model is continuous
    ym = simulate_tf(fit.num, fit.den, u, h, fit.delay_s)
    off = float(np.mean(y - ym))
    ym = ym + off
    return {"fit_percent": fit_percent(y, ym), "residual_rms_m": float(np.sqrt(np.mean((y - ym) ** 2))),
            "offset_m": off, "n_samples": int(t.size)}


# =============================================================================
# PID tuning
# =============================================================================
@dataclass(frozen=True)
class PIDSpec:
    """What the tuned loop must achieve on the fitted plant.

    Parameters
    ----------
    phase_margin_deg : float
        Phase margin at the gain crossover [deg] (PID Tuner's default: 60).
    overshoot_pct : float
        Largest overshoot of the ``step_m`` set-point step [%].
    u_max_V : float
        Largest ``|control voltage|`` during that step, linear response [V] (the supply).
    step_m : float
        Set-point step [m] (the thesis: 30 mm).
    gain_margin_db : float
        Smallest upper gain margin [dB].
    crossover_rad_s : float, optional
        Target gain crossover [rad/s]; ``None``: the crossover whose response settles fastest.
    setpoint_weight : float, optional
        Proportional set-point weight ``b`` in [0, 1]; ``None``: the largest that meets
        ``overshoot_pct`` and ``u_max_V``.
    integral_ratio : float, optional
        ``wc Ti``: the integral corner a factor below the crossover; ``None``: the best of 3, 10, 30.
    derivative_filter_n : float
        ``N``: the derivative filter time constant is ``Td / N``.
    sample_time_s : float, optional
        Period of the sampled controller [s]: the design adds the zero-order hold's half-period
        delay to the plant and keeps ``wc <= 0.2 / sample_time_s`` (emulation design).
    """

    phase_margin_deg: float = 60.0
    overshoot_pct: float = 5.0
    u_max_V: float = 24.0
    step_m: float = 0.030
    gain_margin_db: float = 6.0
    crossover_rad_s: float | None = None
    setpoint_weight: float | None = None
    integral_ratio: float | None = None
    derivative_filter_n: float = 10.0
    sample_time_s: float | None = None

    def __post_init__(self) -> None:
        from helideck.errors import check_range

        check_range("phase_margin_deg", self.phase_margin_deg, 10.0, 89.0, "deg")
        check_positive("overshoot_pct", self.overshoot_pct, strict=False)
        check_positive("u_max_V", self.u_max_V)
        check_finite("step_m", self.step_m)
        if self.step_m == 0.0:
            raise ParameterError("step_m", self.step_m, "nonzero")
        check_positive("gain_margin_db", self.gain_margin_db, strict=False)
        if self.crossover_rad_s is not None:
            check_positive("crossover_rad_s", self.crossover_rad_s)
        if self.setpoint_weight is not None:
            check_range("setpoint_weight", self.setpoint_weight, 0.0, 1.0)
        if self.integral_ratio is not None:
            check_range("integral_ratio", self.integral_ratio, 1.0, 1e4)
        check_range("derivative_filter_n", self.derivative_filter_n, 1.0, 1e3)
        if self.sample_time_s is not None:
            check_positive("sample_time_s", self.sample_time_s)


@dataclass(frozen=True)
class PIDGains:
    """A 2-DOF PID with a first-order derivative filter, derivative on the measurement::

        U = kp (b R - Y) + ki / s (R - Y) - kd s / (tf s + 1) Y

    Units: ``kp`` [V/m], ``ki`` [V/(m s)], ``kd`` [V s/m], ``tf_s`` [s]. The feedback part is
    the parallel PIDF ``C(s) = kp + ki/s + kd s/(tf s + 1)``; ``b`` only shapes the set-point
    response (no proportional or derivative kick at a step).
    """

    kp: float
    ki: float
    kd: float
    tf_s: float
    b: float = 1.0

    def __post_init__(self) -> None:
        for n in ("kp", "ki", "kd"):
            check_finite(n, getattr(self, n))
        check_positive("tf_s", self.tf_s, strict=False)
        check_finite("b", self.b)

    def feedback_tf(self) -> tuple[np.ndarray, np.ndarray]:
        """``C(s)`` numerator and denominator: ``((kp tf + kd) s^2 + (kp + ki tf) s + ki) / (tf s^2 + s)``."""
        return (np.array([self.kp * self.tf_s + self.kd, self.kp + self.ki * self.tf_s, self.ki]),
                np.array([self.tf_s, 1.0, 0.0]))

    def setpoint_tf(self) -> tuple[np.ndarray, np.ndarray]:
        """Set-point path ``kp b + ki/s`` over the same denominator."""
        return (np.array([self.kp * self.b * self.tf_s, self.kp * self.b + self.ki * self.tf_s, self.ki]),
                np.array([self.tf_s, 1.0, 0.0]))

    def as_dict(self) -> dict[str, float]:
        return {"kp_V_m": self.kp, "ki_V_m_s": self.ki, "kd_V_s_m": self.kd, "tf_s": self.tf_s,
                "setpoint_weight": self.b}


def _freq(num, den, w, delay_s=0.0):
    s = 1j * np.asarray(w, float)
    return np.polyval(num, s) / np.polyval(den, s) * np.exp(-s * delay_s)


def _pade(delay_s: float, order: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Pade approximant of ``e^{-s T}`` (hand-written: python-control is a test-only cross-check here)."""
    if delay_s <= 0.0:
        return np.ones(1), np.ones(1)
    k = np.arange(order + 1)
    c = np.array([math.factorial(2 * order - j) * math.factorial(order)
                  / (math.factorial(2 * order) * math.factorial(j) * math.factorial(order - j)) for j in k])
    num = (c * (-delay_s) ** k)[::-1]
    den = (c * delay_s ** k)[::-1]
    return num / den[0], den / den[0]


def _margins(Ln, Ld, delay_s, w):
    """Gain crossover, phase margin, upper gain margin of ``L(jw)`` on the log grid ``w``."""
    L = _freq(Ln, Ld, w, delay_s)
    mag = np.abs(L)
    ph = np.unwrap(np.angle(L))
    lm = np.log(mag)
    out = {"crossover_rad_s": math.nan, "phase_margin_deg": math.nan, "gain_margin_db": math.inf,
           "phase_crossover_rad_s": math.nan, "n_crossovers": 0}
    idx = np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]
    pms = []
    for i in idx:
        f = lm[i] / (lm[i] - lm[i + 1])
        lw = math.log(w[i]) + f * (math.log(w[i + 1]) - math.log(w[i]))
        wc = math.exp(lw)
        p = math.degrees(np.angle(_freq(Ln, Ld, [wc], delay_s)[0]))
        pms.append((((p + 180.0) + 180.0) % 360.0 - 180.0, wc))
    if pms:
        pm, wc = min(pms)
        out.update(crossover_rad_s=wc, phase_margin_deg=pm, n_crossovers=len(pms))
        # gain margin: phase crossings of -180 (mod 360) where |L| < 1
        x = (ph + math.pi) / (2 * math.pi)  # integer at -180 deg + k 360
        j = np.nonzero(np.floor(x[:-1]) != np.floor(x[1:]))[0]
        gms = []
        for i in j:
            tgt = math.floor(max(x[i], x[i + 1]))
            f = (tgt - x[i]) / (x[i + 1] - x[i])
            mg = math.exp(lm[i] + f * (lm[i + 1] - lm[i]))
            if mg < 1.0:
                gms.append((-20.0 * math.log10(mg), math.exp(math.log(w[i]) + f * math.log(w[i + 1] / w[i]))))
        if gms:
            g, wg = min(gms)
            out.update(gain_margin_db=g, phase_crossover_rad_s=wg)
    return out


def step_metrics(t, y, u, r: float, band: float = 0.02) -> dict[str, float]:
    """Metrics of a response ``y`` [m] (from 0) to a set-point step ``r`` [m] with control ``u`` [V].

    ``overshoot_pct`` above ``r``, ``rise_time_s`` 10-90 %, ``settling_time_s`` into ``band`` of
    ``r`` for good (NaN if it never stays), ``peak_u_V`` = max ``|u|``, ``final_m`` the last sample.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    ys = y / r
    i10 = np.argmax(ys >= 0.1)
    i90 = np.argmax(ys >= 0.9)
    rise = float(t[i90] - t[i10]) if ys.max() >= 0.9 else math.nan
    out = np.nonzero(np.abs(ys - 1.0) > band)[0]
    if out.size == 0:
        settle = 0.0
    elif out[-1] + 1 < t.size:
        settle = float(t[out[-1] + 1])
    else:
        settle = math.nan
    return {"overshoot_pct": float(max(0.0, (ys.max() - 1.0) * 100.0)), "undershoot_pct": float(max(0.0, -ys.min() * 100)),
            "rise_time_s": rise, "settling_time_s": settle, "peak_u_V": float(np.max(np.abs(u))),
            "final_m": float(y[-1]), "peak_time_s": float(t[int(np.argmax(ys))])}


def pid_loop(num, den, gains: PIDGains, delay_s: float = 0.0) -> dict[str, np.ndarray]:
    """Closed-loop polynomials with unity feedback: ``L``, ``Y/R``, ``U/R`` (delay by a 3rd-order Pade)."""
    b, a = _monic(num, den)
    pn, pd = _pade(delay_s)
    B = np.polymul(b, pn)
    A = np.polymul(a, pd)
    cn, cd = gains.feedback_tf()
    rn, _ = gains.setpoint_tf()
    Ln = np.polymul(B, cn)
    Ld = np.polymul(A, cd)
    char = np.polyadd(Ld, Ln)
    char = np.trim_zeros(char, "f")
    return {"L_num": np.polymul(b, cn), "L_den": np.polymul(a, cd), "char": char, "A": A, "B": B,
            "yr_num": np.polymul(B, rn), "ur_num": np.polymul(A, rn), "den": char}


def _analyse(num, den, gains: PIDGains, delay_s: float, n: int, t_end_s: float | None) -> dict[str, Any]:
    """Margins, closed-loop poles and the unit-step responses split by set-point path.

    ``Y/R = b Y_P + Y_I`` and ``U/R = b U_P + U_I`` (the set-point weight enters linearly), so
    one analysis serves every ``b``.
    """
    cl = pid_loop(num, den, gains, delay_s)
    poles = np.roots(cl["char"])
    stable = bool(np.all(poles.real < 0.0))
    mags = np.abs(np.concatenate([np.roots(den), np.roots(num) if np.size(num) > 1 else [], poles]))
    mags = mags[mags > 0]
    lo = max(mags.min() * 1e-3, 1e-9) if mags.size else 1e-6
    hi = (mags.max() * 1e3) if mags.size else 1e6
    if delay_s > 0:
        hi = max(hi, 1e3 / delay_s)
    w = np.logspace(math.log10(lo), math.log10(hi), 6000)
    out: dict[str, Any] = dict(_margins(cl["L_num"], cl["L_den"], delay_s, w))
    out.update(stable=stable, poles=poles)
    if stable:
        slow = float(np.min(np.abs(poles.real)))
        wc = out["crossover_rad_s"] if math.isfinite(out["crossover_rad_s"]) else slow
        te = t_end_s if t_end_s is not None else float(min(max(8.0 / slow, 20.0 / wc), 400.0 / wc))
        dt = te / n
        step = np.ones(n + 1)
        B = cl["B"]
        A = cl["A"]
        g = gains
        rp = np.array([g.kp * g.tf_s, g.kp, 0.0])  # kp over s (tf s + 1)
        ri = np.array([0.0, g.ki * g.tf_s, g.ki])  # ki / s over the same
        out.update(t=np.arange(n + 1) * dt,
                   yP=simulate_tf(np.polymul(B, rp), cl["char"], step, dt),
                   yI=simulate_tf(np.polymul(B, ri), cl["char"], step, dt),
                   uP=simulate_tf(np.polymul(A, rp), cl["char"], step, dt),
                   uI=simulate_tf(np.polymul(A, ri), cl["char"], step, dt))
    return out


_NAN_STEP = dict(overshoot_pct=math.nan, undershoot_pct=math.nan, rise_time_s=math.nan, settling_time_s=math.nan,
                 peak_u_V=math.nan, final_m=math.nan, peak_time_s=math.nan)


def _with_step(an: dict[str, Any], b: float, r: float) -> dict[str, Any]:
    out = {k: v for k, v in an.items() if k not in ("yP", "yI", "uP", "uI")}
    if not an["stable"]:
        out.update(_NAN_STEP, t=np.zeros(0), y=np.zeros(0), u=np.zeros(0))
        return out
    y = (b * an["yP"] + an["yI"]) * r
    u = (b * an["uP"] + an["uI"]) * r
    out.update(step_metrics(an["t"], y, u, r))
    out.update(y=y, u=u)
    return out


def pid_report(num, den, gains: PIDGains, spec: PIDSpec | None = None, delay_s: float = 0.0,
               n: int = 4000, t_end_s: float | None = None) -> dict[str, Any]:
    """What ``gains`` achieve on ``num/den e^{-s delay}``: margins, poles, step metrics and the step response.

    Returns a dict with ``phase_margin_deg``, ``gain_margin_db`` (upper), ``crossover_rad_s``,
    ``stable``, ``poles``, ``overshoot_pct``, ``rise_time_s`` (10-90 %), ``settling_time_s`` (2 %),
    ``peak_u_V``, ``final_m`` and the arrays ``t``, ``y``, ``u`` of the linear ``spec.step_m``
    response (the delay as a 3rd-order Pade approximant in the time domain, exact in frequency).
    """
    sp = spec if spec is not None else PIDSpec()
    b, a = _monic(num, den)
    return _with_step(_analyse(b, a, gains, check_positive("delay_s", delay_s, strict=False), n, t_end_s),
                      gains.b, sp.step_m)


@dataclass(frozen=True)
class PIDTuning:
    """Result of :func:`tune_pid`: the gains, what they achieve, and which specs hold."""

    gains: PIDGains
    spec: PIDSpec
    achieved: dict[str, Any]
    meets: dict[str, bool]
    candidates: Table

    @property
    def ok(self) -> bool:
        return all(self.meets.values())

    def summary(self) -> dict[str, Any]:
        keys = ("phase_margin_deg", "gain_margin_db", "crossover_rad_s", "overshoot_pct", "rise_time_s",
                "settling_time_s", "peak_u_V", "final_m", "stable")
        return {k: self.achieved[k] for k in keys}


def _gains_at(num, den, delay_s, wc, sp: PIDSpec, beta: float) -> PIDGains | None:
    """PIDF with ``|L(j wc)| = 1``, ``arg L(j wc) = -180 + PM`` and ``Ti = beta / wc``, or None.

    ``C/kp = 1 - j/beta + j x/(1 + j x/N)`` at ``wc`` with ``x = wc Td``: its phase rises from
    ``-atan(1/beta)`` (x = 0) to a maximum; ``x`` is the root on that rising branch. If the PI
    (``x = 0``) already leaves at least the margin asked for, it is a PI (``Td = 0``) and the margin
    exceeds the spec (an integrating plant at a low crossover).
    """
    g = _freq(num, den, [wc], delay_s)[0]
    need = math.radians(-180.0 + sp.phase_margin_deg) - np.angle(g)
    need = (need + math.pi) % (2 * math.pi) - math.pi
    N = sp.derivative_filter_n

    def phase(x):
        return np.angle(1.0 - 1j / beta + 1j * x / (1.0 + 1j * x / N))

    p0 = -math.atan(1.0 / beta)
    if need <= p0:  # the PI alone leaves at least the margin asked for: no derivative (margin > spec)
        kp = 1.0 / (abs(g) * abs(1.0 - 1j / beta))
        return PIDGains(kp=kp, ki=kp * wc / beta, kd=0.0, tf_s=0.0, b=1.0)
    x = np.logspace(-4, 4, 2001)
    ph = phase(x)
    k = int(np.argmax(ph))
    if not need < ph[k]:
        return None
    i = int(np.nonzero(ph[: k + 1] >= need)[0][0])
    if i == 0:
        lx = math.log10(x[0])
    else:
        lx = optimize.brentq(lambda v: float(phase(10.0 ** v) - need), math.log10(x[i - 1]), math.log10(x[i]),
                             xtol=1e-13)
    xs = 10.0 ** lx
    td = xs / wc
    cmag = abs(1.0 - 1j / beta + 1j * xs / (1.0 + 1j * xs / N))
    kp = 1.0 / (abs(g) * cmag)
    return PIDGains(kp=kp, ki=kp * wc / beta, kd=kp * td, tf_s=td / N, b=1.0)


def _with_b(g: PIDGains, b: float) -> PIDGains:
    return PIDGains(g.kp, g.ki, g.kd, g.tf_s, b)


def _meets(rep, sp: PIDSpec, tol=1e-6) -> dict[str, bool]:
    return {
        "stable": bool(rep["stable"]),
        "phase_margin": bool(rep["phase_margin_deg"] >= sp.phase_margin_deg - 0.1),
        "gain_margin": bool(rep["gain_margin_db"] >= sp.gain_margin_db - 1e-6),
        "overshoot": bool(rep["overshoot_pct"] <= sp.overshoot_pct + tol),
        "voltage": bool(rep["peak_u_V"] <= sp.u_max_V * (1 + tol)),
        "settles": bool(math.isfinite(rep["settling_time_s"])),
    }


def _best_b(an: dict[str, Any], sp: PIDSpec) -> tuple[float, dict]:
    """Largest set-point weight in [0, 1] whose step keeps overshoot and |u| within spec (bisection)."""
    r = sp.step_m
    if sp.setpoint_weight is not None or not an["stable"]:
        bw = 1.0 if sp.setpoint_weight is None else sp.setpoint_weight
        return bw, _with_step(an, bw, r)

    def good(rep):
        m = _meets(rep, sp)
        return m["overshoot"] and m["voltage"]

    rep = _with_step(an, 1.0, r)
    if good(rep):
        return 1.0, rep
    r0 = _with_step(an, 0.0, r)
    if not good(r0):
        return 0.0, r0
    lo_b, hi_b, rep = 0.0, 1.0, r0
    for _ in range(16):
        mid = 0.5 * (lo_b + hi_b)
        rm = _with_step(an, mid, r)
        if good(rm):
            lo_b, rep = mid, rm
        else:
            hi_b = mid
    return lo_b, rep


def tune_pid(num, den, spec: PIDSpec | None = None, delay_s: float = 0.0, *, n_grid: int = 40) -> PIDTuning:
    """Tune a 2-DOF PIDF (:class:`PIDGains`) for the plant ``num/den e^{-s delay}`` to ``spec``.

    Method (loop shaping at a crossover, like MATLAB's PID Tuner, which targets a crossover with a
    60 deg phase margin): for a crossover ``wc`` and an integral corner ``Ti = integral_ratio / wc``
    the derivative time is solved so that ``arg L(j wc) = -180 deg + phase_margin`` (rising branch
    of the PIDF phase; a PI if less phase is needed), and ``kp`` so that ``|L(j wc)| = 1``. The
    set-point weight ``b`` is the largest in [0, 1] whose linear ``step_m`` response keeps the
    overshoot and ``|u|`` within the spec (bisection). Over a log grid of ``wc`` (or at
    ``spec.crossover_rad_s``) and the integral ratios 3, 10, 30 (or ``spec.integral_ratio``), the
    candidate that meets every spec (stable, phase and gain margins, overshoot, voltage) with the
    shortest 2 % settling time wins.

    Raises
    ------
    ParameterError
        No crossover meets the specs (the message names the limiting one), or the given
        ``crossover_rad_s`` cannot meet them.
    """
    sp = spec if spec is not None else PIDSpec()
    b, a = _monic(num, den)
    dl = check_positive("delay_s", delay_s, strict=False)
    if sp.sample_time_s is not None:
        dl += 0.5 * sp.sample_time_s  # the zero-order hold's average delay
    if sp.crossover_rad_s is not None:
        grid = np.array([sp.crossover_rad_s])
    else:
        mags = np.abs(np.concatenate([np.roots(a), np.roots(b) if b.size > 1 else []]))
        mags = mags[mags > 1e-12]
        wref = float(mags.max()) if mags.size else 1.0
        if dl > 0:
            wref = max(wref, 1.0 / dl) if mags.size else 1.0 / dl
        top = wref * 30.0
        if sp.sample_time_s is not None:
            top = min(top, 0.2 / sp.sample_time_s)
        grid = np.logspace(math.log10(top * 1e-6), math.log10(top), n_grid)
    betas = (3.0, 10.0, 30.0) if sp.integral_ratio is None else (sp.integral_ratio,)
    rows = []
    best = None
    fails: dict[str, int] = {}
    for wc in grid:
        for beta in betas:
            g = _gains_at(b, a, dl, float(wc), sp, beta)
            if g is None:
                rows.append((float(wc), beta, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan,
                             math.nan, "no PID shape reaches the phase margin"))
                fails["phase_margin"] = fails.get("phase_margin", 0) + 1
                continue
            bw, rep = _best_b(_analyse(b, a, g, dl, 4000, None), sp)
            m = _meets(rep, sp)
            gg = _with_b(g, bw)
            verdict = "ok" if all(m.values()) else "fails " + ",".join(k for k, v in m.items() if not v)
            rows.append((float(wc), beta, gg.kp, gg.ki, gg.kd, bw, rep["overshoot_pct"], rep["peak_u_V"],
                         rep["settling_time_s"], verdict))
            if all(m.values()):
                key = rep["settling_time_s"]
                if best is None or key < best[0]:
                    best = (key, gg)
            else:
                for k, v in m.items():
                    if not v:
                        fails[k] = fails.get(k, 0) + 1
    table = Table("pid_candidates", "PID candidates over the crossover grid",
                  ("crossover_rad_s", "integral_ratio", "kp_V_m", "ki_V_m_s", "kd_V_s_m", "setpoint_weight",
                   "overshoot_pct", "peak_u_V", "settling_2pct_s", "verdict"), tuple(rows), digits=5)
    if best is None:
        worst = max(fails, key=fails.get) if fails else "unknown"
        name = "crossover_rad_s" if sp.crossover_rad_s is not None else "spec"
        val = sp.crossover_rad_s if sp.crossover_rad_s is not None else (
            f"PM {sp.phase_margin_deg:g} deg, OS {sp.overshoot_pct:g} %, |u| {sp.u_max_V:g} V")
        raise ParameterError(name, val, "achievable on this plant", detail=f"no candidate crossover passes: {worst}")
    gains = best[1]
    full = pid_report(b, a, gains, sp, dl)
    return PIDTuning(gains=gains, spec=sp, achieved=full, meets=_meets(full, sp, tol=1e-3), candidates=table)


class DiscretePID:
    """The sampled 2-DOF PIDF a rig runs at a fixed period (voltage out, position in).

    Positions are taken relative to the origin ``y0`` of :meth:`reset` (the operating point, so the
    set-point weight acts on the step, not on the absolute length): with ``e = r - y``,
    ``u = sat(kp (b (r - y0) - (y - y0)) + I - D)``, ``I += ki dt e`` (forward Euler, frozen while
    the output is clamped and the error would drive it further: conditional-integration
    anti-windup), ``D`` the backward-Euler filtered derivative of ``y``:
    ``D = (tf D + kd (y - y_prev)) / (tf + dt)``.
    """

    def __init__(self, gains: PIDGains, dt_s: float, u_max_V: float = 24.0) -> None:
        if not isinstance(gains, PIDGains):
            raise ParameterError("gains", type(gains).__name__, "a PIDGains")
        self.gains = gains
        self.dt_s = check_positive("dt_s", dt_s)
        self.u_max_V = check_positive("u_max_V", u_max_V)
        self.reset()

    def reset(self, y0: float | None = None) -> None:
        """Zero the integral and the derivative; ``y0`` the origin (default: the first measurement)."""
        self._i = 0.0
        self._d = 0.0
        self._y = None if y0 is None else float(y0)
        self._o = None if y0 is None else float(y0)

    def step(self, r: float, y: float) -> float:
        """One period: reference and measured position [m] -> voltage [V]."""
        g = self.gains
        h = self.dt_s
        if self._o is None:
            self._o = y
        if self._y is None:
            self._y = y
        self._d = (g.tf_s * self._d + g.kd * (y - self._y)) / (g.tf_s + h)
        self._y = y
        e = r - y
        v = g.kp * (g.b * (r - self._o) - (y - self._o)) + self._i - self._d
        u = min(self.u_max_V, max(-self.u_max_V, v))
        if u == v or (u > v) == (e > 0):  # not clamped, or the error drives it back inside
            self._i += g.ki * h * e
        return u


# =============================================================================
# physics and the thesis
# =============================================================================
def steady_speed_per_volt(params: ActuatorParams, volts: float, load_N: float = 0.0) -> float:
    """Steady rod speed per volt of the LA23 model driven by a voltage ``volts`` [m/s per V].

    The DC motor behind an H-bridge referred to the rod: ``V = R i + K_e w``, motor force
    ``x = K_e i``, and at steady sliding (``docs/actuators.md``) ``x = F_c sgn w + b w + G``
    with the screw law ``G = load / eta`` when the motor lifts the load, ``eta_b load`` when the
    load assists (``load_N`` > 0 opposes extension). Hence
    ``w = (K_e V / R - F_c sgn w - G) / (K_e^2 / R + b)``; returns ``w / V`` (0 if it cannot move).
    The no-load value at the supply voltage is ``no_load_speed_m_s / supply_voltage_V``.
    """
    if not isinstance(params, ActuatorParams) or params.kind != ELECTRIC:
        raise ParameterError("params", getattr(params, "name", params), "an electric ActuatorParams")
    v = check_finite("volts", volts)
    if v == 0.0:
        raise ParameterError("volts", v, "nonzero")
    F = check_finite("load_N", load_N)
    ke = params.back_emf_constant_V_s_m
    R = params.winding_resistance_ohm
    sgn = 1.0 if v > 0 else -1.0
    drive = ke * abs(v) / R  # motor force at stall with this voltage [N]
    # load referred to the direction of motion: +F opposes extension (sgn > 0)
    opp = F * sgn
    G = opp / params.screw_efficiency if opp > 0 else params.backdrive_efficiency * opp
    w = (drive - params.coulomb_friction_N - G) / (ke * ke / R + params.viscous_friction_N_s_m)
    return float(max(0.0, w) / abs(v))


def table_5_5_comparison(fit: TFFit, supply_V: float = lab_tf.SUPPLY_V,
                         datasheet: ActuatorParams | None = None) -> Table:
    """The fitted model beside the three Table 5.5 rows read in s and in ms.

    Columns: poles, zero, velocity gain ``b0/a1`` [m/s per V], speed at ``supply_V``, the fast
    time constant and the RHP zero read as a dead time ``2/z``. Only for the thesis structure.
    """
    if (fit.n_poles, fit.n_zeros) != THESIS_STRUCTURE:
        raise ParameterError("fit", f"{fit.n_poles} poles, {fit.n_zeros} zeros", "the thesis structure (2 poles, 1 zero)")
    rows = []
    p = np.sort(np.roots(fit.den).real)
    z = -fit.num[1] / fit.num[0] if fit.num[0] != 0 else math.inf
    kv = fit.velocity_gain_m_s_V
    rows.append(("fit", "s", float(fit.num[0]), float(fit.num[1]), float(fit.den[1]), float(fit.den[2]),
                 float(p[0]), float(p[1]), float(z), kv, kv * supply_V * 1e3, float(-1.0 / p[0]),
                 float(2.0 / z) if z > 0 else math.nan))
    for tf in lab_tf.TABLE_5_5:
        for unit in ("s", "ms"):
            o = lab_tf.open_loop(tf, unit, supply_V)
            num, den, _ = lab_tf.scaled(tf, unit)
            rows.append((f"G{tf.actuator}", unit, float(num[0]), float(num[1]), float(den[1]), float(den[2]),
                         o["pole_fast"], o["pole_slow"], o["zero"], o["velocity_gain_m_s_V"],
                         o["speed_at_supply_m_s"] * 1e3, o["mech_time_constant_s"], o["zero_delay_equiv_s"]))
    notes = ["Table 5.5 coefficients converted to seconds under each time-unit hypothesis "
             "(lab_tf.scaled: s -> s/1000 for ms)."]
    if datasheet is not None:
        notes.append(f"Data-sheet no-load speed of {datasheet.name}: {datasheet.no_load_speed_m_s * 1e3:.4g} mm/s at "
                     f"{datasheet.supply_voltage_V:g} V = {datasheet.no_load_speed_m_s / datasheet.supply_voltage_V:.4g} "
                     "m/s per V.")
    return Table("characterise_vs_table_5_5", "Fitted (b1 s + b0)/(s^2 + a1 s + a0) vs thesis Table 5.5",
                 ("model", "time_unit", "b1", "b0", "a1", "a0", "pole_fast_rad_s", "pole_slow_rad_s", "zero_rad_s",
                  "velocity_gain_m_s_V", "speed_at_supply_mm_s", "fast_tau_s", "zero_as_delay_s"),
                 tuple(rows), source=lab_tf.SOURCE, notes=tuple(notes), digits=5)


