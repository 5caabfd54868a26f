"""The motion reference unit (MRU) under the helideck: rate, latency, noise, bias, dropouts, freezes.

:func:`sample` turns the true motion of the helideck (given at a high rate, in the project's convention,
``docs/conventions.md``) into what an MRU delivers: samples on the MRU's own clock at ``rate_hz``, each
reporting the motion ``latency_s`` earlier, with white Gaussian noise, constant biases, optional
quantisation, missing samples (dropouts) and frozen samples. Everything stays in SI and radians in the
project's signs (roll + = port up, pitch + = bow **down**, heave + = up, yaw about +z); the wire formats
(TSS1, EM3000) and their signs live only in :mod:`helideck.io.mru_codecs`.

Model, per MRU sample ``k`` (emitted at ``t_k = k / rate_hz``)::

    y_k = x_true(t_k - latency_s) + b + n_k,      n_k ~ N(0, diag(s_roll^2, s_pitch^2, s_heave^2, s_yaw^2))

with ``x_true`` linearly interpolated between the given samples (yaw unwrapped first, the result wrapped
into (-pi, pi]). Further channels (rates, ...) are interpolated and passed through without noise.

Defaults and where they come from (``/work/shared/REFERENCES.md`` section 3.4 and the sources it names):

* ``rate_hz = 50``: Hemisphere Vector receivers output TSS1 at 20 Hz, 50 Hz with capable firmware; the
  Seatex MRU 5 outputs "up to 100 Hz" (third-party write-up, medium trust,
  https://www.chnfcs.com/manual/KONGSBERG-Seatex-MRU-5.html?pagenum=2).
* ``heave`` sigma = max(5 cm, 5 % of the heave amplitude): the MRU 5 class figure "5 cm or 5 %, whichever
  is larger" (same page). "Amplitude" is taken as the significant heave amplitude ``2 std(heave)`` of the
  record unless the caller gives one (:func:`heave_sigma_m`).
* roll/pitch sigma = 0.02 deg: the class figure asked for by the project brief. **Unverified**: the same
  third-party page gives 0.03 deg RMS for the MRU 5; set ``roll_noise_rad``/``pitch_noise_rad`` to suit
  the unit actually fitted.
* ``latency_s = 5 ms``: an ASSUMED figure (no source found for the output latency of a marine MRU); serial
  transmission time is extra (27 bytes of TSS1 at 9600 baud, 8N1, take 28 ms).
* Noise is white (independent per sample). A real MRU's heave error is coloured (its high-pass heave
  filter); this model is for the control loop's measurement noise and the fault tests, not for heave-filter
  studies.

Faults (``REFERENCES.md`` section 8, rows A1/A2/A5): dropouts are missing samples (``valid = False``,
values NaN), frozen samples repeat the last fresh value **and its sensor timestamp** (a non-advancing
``stamp_s``, fault A2) while ``t_s`` keeps advancing. Both come in bursts from a two-state Markov chain
(Gilbert model) with a given long-run fraction and mean burst length; bursts are drawn as geometric run
lengths, vectorised (no loop over samples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike

from helideck.errors import ParameterError, check_finite, check_positive

__all__ = [
    "MRUSpec",
    "MRUSamples",
    "SampleStatus",
    "sample",
    "heave_sigma_m",
    "burst_mask",
    "ROLL",
    "PITCH",
    "HEAVE",
    "YAW",
]

#: Column indices of the motion channels (input and output): roll, pitch [rad], heave [m], yaw [rad].
ROLL, PITCH, HEAVE, YAW = 0, 1, 2, 3


class SampleStatus(IntEnum):
    """What happened to one MRU sample (ground truth of the fault injection)."""

    OK = 0  #: fresh sample
    DROPOUT = 1  #: missing: never delivered (``valid = False``, values NaN)
    FROZEN = 2  #: delivered, but repeats the last fresh value and sensor timestamp (fault A2)


@dataclass(frozen=True, kw_only=True)
class MRUSpec:
    """Immutable description of an MRU. SI units and radians; ``seed`` is required.

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``; the same spec and input give the same output.
    rate_hz : float
        Output rate [Hz] (default 50).
    roll_noise_rad, pitch_noise_rad : float
        Standard deviation of the white roll and pitch noise [rad] (default 0.02 deg).
    heave_noise_m : float
        Floor of the heave noise standard deviation [m] (default 0.05).
    heave_noise_frac : float
        Proportional part: sigma = max(heave_noise_m, heave_noise_frac * amplitude) (default 0.05).
    yaw_noise_rad : float
        Standard deviation of the yaw noise [rad] (default 0).
    roll_bias_rad, pitch_bias_rad, heave_bias_m, yaw_bias_rad : float
        Constant biases added to every sample [rad, m] (default 0).
    latency_s : float
        Age of the motion a sample reports when it is emitted [s] (default 0.005, assumed).
    dropout_prob : float
        Long-run probability that a sample is missing, in [0, 1) (default 0).
    dropout_mean_len : float
        Mean length of a dropout burst [samples], >= 1 (default 1: isolated losses).
    freeze_prob, freeze_mean_len : float
        The same for frozen samples (default 0, 1).
    angle_lsb_rad, heave_lsb_m : float
        Quantisation steps applied to the output (0 = none; 0.01 deg and 0.01 m emulate TSS1/EM3000).
    heave_noise_bandwidth_hz : float
        0 (default): white heave noise. > 0: the heave error is coloured, white noise through a 2nd-order
        low-pass of this bandwidth rescaled to the same sigma. An MRU's heave is double-integrated
        acceleration through its heave filter; its "5 cm or 5 %" error is that filter's slowly varying
        error, not sample-to-sample noise (white 5 cm noise would put 0.2 m/s of noise on the heave rate).
    """

    seed: int
    rate_hz: float = 50.0
    roll_noise_rad: float = math.radians(0.02)
    pitch_noise_rad: float = math.radians(0.02)
    heave_noise_m: float = 0.05
    heave_noise_frac: float = 0.05
    yaw_noise_rad: float = 0.0
    roll_bias_rad: float = 0.0
    pitch_bias_rad: float = 0.0
    heave_bias_m: float = 0.0
    yaw_bias_rad: float = 0.0
    latency_s: float = 0.005
    dropout_prob: float = 0.0
    dropout_mean_len: float = 1.0
    freeze_prob: float = 0.0
    freeze_mean_len: float = 1.0
    angle_lsb_rad: float = 0.0
    heave_lsb_m: float = 0.0
    heave_noise_bandwidth_hz: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError("seed", self.seed, "an integer >= 0")
        check_positive("rate_hz", self.rate_hz)
        for name in ("roll_noise_rad", "pitch_noise_rad", "heave_noise_m", "heave_noise_frac", "yaw_noise_rad",
                     "latency_s", "angle_lsb_rad", "heave_lsb_m", "heave_noise_bandwidth_hz"):
            check_positive(name, getattr(self, name), strict=False)
        for name in ("roll_bias_rad", "pitch_bias_rad", "heave_bias_m", "yaw_bias_rad"):
            check_finite(name, getattr(self, name))
        for p, L in (("dropout", self.dropout_mean_len), ("freeze", self.freeze_mean_len)):
            frac = getattr(self, f"{p}_prob")
            check_finite(f"{p}_mean_len", L)
            if L < 1.0:
                raise ParameterError(f"{p}_mean_len", L, ">= 1 sample")
            check_finite(f"{p}_prob", frac)
            hi = L / (L + 1.0)  # bursts separated by >= 1 good sample
            if not (0.0 <= frac <= hi):
                raise ParameterError(f"{p}_prob", frac, f"within [0, {hi:.6g}]",
                                     f"with mean burst length {L:.6g} samples")

    @property
    def period_s(self) -> float:
        """Sample period ``1 / rate_hz`` [s]."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class MRUSamples:
    """What the MRU delivered. Rows are MRU samples on its own clock.

    Attributes
    ----------
    t_s : (M,) [s]
        Emission time of each sample on the MRU clock, ``k / rate_hz``; always advancing (it is what a
        receiver's clock would see, less the transport delay).
    stamp_s : (M,) [s]
        The sensor's time of validity, ``t_s - latency_s`` for fresh samples; repeats the last fresh
        stamp for frozen samples (fault A2: a non-advancing timestamp). NaN for dropouts.
    values : (M, k)
        Measured channels in the project's convention: roll, pitch [rad], heave [m], then yaw [rad] and any
        further channels as given. NaN for dropouts.
    valid : (M,) bool
        True where a sample was delivered (``status != DROPOUT``). Frozen samples *are* delivered.
    status : (M,) int8
        :class:`SampleStatus` codes.
    heave_sigma_m : float
        The heave noise standard deviation that was used [m].
    spec : MRUSpec
        The spec that made the samples.
    """

    t_s: np.ndarray
    stamp_s: np.ndarray
    values: np.ndarray
    valid: np.ndarray
    status: np.ndarray
    heave_sigma_m: float
    spec: MRUSpec = field(repr=False)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def dropout_fraction(self) -> float:
        """Fraction of samples missing."""
        return float(np.mean(self.status == SampleStatus.DROPOUT)) if len(self) else 0.0

    @property
    def frozen_fraction(self) -> float:
        """Fraction of samples frozen."""
        return float(np.mean(self.status == SampleStatus.FROZEN)) if len(self) else 0.0


def heave_sigma_m(spec: MRUSpec, heave_amplitude_m: float) -> float:
    """Heave noise standard deviation: ``max(heave_noise_m, heave_noise_frac * amplitude)`` [m].

    The MRU 5 class accuracy "5 cm or 5 %, whichever is larger" (REFERENCES.md section 3.4 source).
    """
    a = check_positive("heave_amplitude_m", heave_amplitude_m, strict=False)
    return max(spec.heave_noise_m, spec.heave_noise_frac * a)


def burst_mask(rng: np.random.Generator, n: int, fraction: float, mean_len: float) -> np.ndarray:
    """Boolean mask of ``n`` samples, True in bursts (two-state Markov chain / Gilbert model).

    Bad runs are geometric with mean ``mean_len`` (>= 1), good runs geometric with mean
    ``mean_len (1 - fraction) / fraction``, so the long-run True fraction is ``fraction``; the chain
    starts in its stationary distribution. Vectorised: whole runs are drawn at once.
    """
    if n <= 0 or fraction <= 0.0:
        return np.zeros(max(n, 0), dtype=bool)
    p_bad = 1.0 / mean_len  # P(bad -> good)
    p_good = min(1.0, fraction / ((1.0 - fraction) * mean_len))  # P(good -> bad)
    cycle = 1.0 / p_good + mean_len
    start_bad = bool(rng.random() < fraction)
    lengths = np.empty(0, dtype=np.int64)
    while lengths.sum() < n:  # loops over batches of runs (normally once), never over samples
        m = int(1.2 * n / cycle) + 16
        good = rng.geometric(p_good, m)
        bad = rng.geometric(p_bad, m)
        pair = np.column_stack([bad, good] if start_bad else [good, bad]).ravel()
        lengths = np.concatenate([lengths, pair])
    states = np.zeros(lengths.shape[0], dtype=bool)
    states[(0 if start_bad else 1)::2] = True
    return np.repeat(states, lengths)[:n]


def _as_record(t_true: ArrayLike, motion_true: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_true, dtype=float)
    x = np.asarray(motion_true, dtype=float)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ParameterError("t_true", f"shape {t.shape}", "1-D with at least 2 samples")
    if x.ndim != 2 or x.shape[0] != t.shape[0] or x.shape[1] < 3:
        raise ParameterError("motion_true", f"shape {x.shape}",
                             f"(N, k) with N = {t.shape[0]} and k >= 3 (roll, pitch, heave[, yaw, ...])")
    if not np.all(np.isfinite(t)):
        raise ParameterError("t_true", "non-finite entries", "finite")
    if not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(x))[0]
        raise ParameterError("motion_true", f"{x[tuple(bad)]} at row {bad[0]}, column {bad[1]}", "finite")
    d = np.diff(t)
    if np.any(d <= 0.0):
        i = int(np.argmax(d <= 0.0))
        raise ParameterError("t_true", f"t[{i + 1}] - t[{i}] = {d[i]:.6g} s", "strictly increasing")
    return t, x


def _wrap_pi(a: np.ndarray) -> np.ndarray:
    """Angles into (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def sample(spec: MRUSpec, t_true: ArrayLike, motion_true: ArrayLike, *,
           heave_amplitude_m: float | None = None) -> MRUSamples:
    """What the MRU ``spec`` outputs when the helideck moves as ``motion_true(t_true)``.

    Parameters
    ----------
    spec : MRUSpec
    t_true : (N,) [s]
        Strictly increasing times of the true motion (any rate; normally well above ``spec.rate_hz``).
    motion_true : (N, k), k >= 3
        True motion in the project's convention: roll, pitch [rad], heave [m], optionally yaw [rad] and
        further channels (rates, accelerations), which are interpolated and passed through noise-free.
    heave_amplitude_m : float, optional
        Heave amplitude for the proportional heave noise [m]; default ``2 std(heave)`` of the record
        (the significant amplitude). Give it explicitly to keep the noise level equal across records.

    Returns
    -------
    MRUSamples
        Samples at ``t_k = k / rate_hz`` for every integer ``k`` with ``t_k - latency_s`` inside
        ``[t_true[0], t_true[-1]]``.

    Raises
    ------
    ParameterError
        Malformed input, or a record shorter than one MRU period.
    """
    t, x = _as_record(t_true, motion_true)
    n_ch = x.shape[1]
    lat = spec.latency_s
    rate = spec.rate_hz
    eps = 1e-9
    k0 = math.ceil((t[0] + lat) * rate - eps)
    k1 = math.floor((t[-1] + lat) * rate + eps)
    if k1 < k0:
        raise ParameterError("t_true", f"span {t[-1] - t[0]:.6g} s", f"long enough for one MRU sample "
                             f"(period {1.0 / rate:.6g} s)")
    t_k = np.arange(k0, k1 + 1, dtype=float) / rate
    t_eval = np.clip(t_k - lat, t[0], t[-1])
    m = t_k.shape[0]

    # one draw order, whatever the channels: noise (m, 4), dropout runs, freeze runs
    rng = np.random.default_rng(spec.seed)
    noise = rng.standard_normal((m, 4))
    dropped = burst_mask(rng, m, spec.dropout_prob, spec.dropout_mean_len)
    frozen = burst_mask(rng, m, spec.freeze_prob, spec.freeze_mean_len)
    frozen[0] = False  # nothing to repeat before the first sample

    if spec.heave_noise_bandwidth_hz > 0.0 and m > 16:
        # coloured heave error: the white draw through a 2nd-order Butterworth low-pass (zero phase),
        # rescaled to unit variance, so sigma keeps its meaning. Padded at both ends with white draws of
        # their own (a second stream of the seed: the main draw order is unchanged) over 10 time constants
        # of the filter, so that both passes are settled where the record begins and ends: scipy's
        # default padding (the record's odd mirror, 3 x the order) made the first white value a start-up
        # transient of ~10 sigma decaying over 2 s; a mirror (even) pad doubles the variance at the edge
        # (issue 15)
        from scipy.signal import butter, sosfiltfilt

        fc = min(spec.heave_noise_bandwidth_hz, 0.45 * rate)
        pad = int(math.ceil(10.0 * rate / (2.0 * math.pi * fc)))
        ends = np.random.default_rng([spec.seed, 1]).standard_normal((2, pad))
        h = sosfiltfilt(butter(2, fc, btype="low", fs=rate, output="sos"),
                        np.concatenate([ends[0], noise[:, HEAVE], ends[1]]), padtype=None)[pad:pad + m]
        noise[:, HEAVE] = h / max(float(np.std(h)), 1e-300)
    amp = 2.0 * float(np.std(x[:, HEAVE])) if heave_amplitude_m is None else heave_amplitude_m
    s_h = heave_sigma_m(spec, amp)

    y = np.empty((m, n_ch))
    for j in range(n_ch):  # loop over channels, not samples
        col = np.unwrap(x[:, j]) if j == YAW else x[:, j]
        y[:, j] = np.interp(t_eval, t, col)
    sig = np.array([spec.roll_noise_rad, spec.pitch_noise_rad, s_h, spec.yaw_noise_rad])
    bias = np.array([spec.roll_bias_rad, spec.pitch_bias_rad, spec.heave_bias_m, spec.yaw_bias_rad])
    nn = min(n_ch, 4)
    y[:, :nn] += bias[:nn] + noise[:, :nn] * sig[:nn]
    if spec.angle_lsb_rad > 0.0:
        for j in (ROLL, PITCH, YAW):
            if j < n_ch:
                y[:, j] = np.round(y[:, j] / spec.angle_lsb_rad) * spec.angle_lsb_rad
    if spec.heave_lsb_m > 0.0:
        y[:, HEAVE] = np.round(y[:, HEAVE] / spec.heave_lsb_m) * spec.heave_lsb_m
    if n_ch > YAW:
        y[:, YAW] = _wrap_pi(y[:, YAW])
    stamp = t_k - lat

    # frozen: repeat the last fresh (non-frozen) sample's value and stamp
    idx = np.where(frozen, 0, np.arange(m))
    np.maximum.accumulate(idx, out=idx)
    y = y[idx]
    stamp = stamp[idx]

    status = np.full(m, SampleStatus.OK, dtype=np.int8)
    status[frozen] = SampleStatus.FROZEN
    status[dropped] = SampleStatus.DROPOUT
    y[dropped] = np.nan
    stamp[dropped] = np.nan
    return MRUSamples(t_s=t_k, stamp_s=stamp, values=y, valid=~dropped, status=status,
                      heave_sigma_m=s_h, spec=spec)
