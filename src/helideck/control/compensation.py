"""Motion-compensation references: MRU samples in, leg-length references out (thesis §1.5, SOMIM 2018 Fig 11).

The MRU under the helideck reports the deck's roll, pitch, heave (and yaw) at its own rate, a latency after
the motion happened (:mod:`helideck.sea.mru`). The controller runs at ``1 / dt``. Per control step:

1. **Track, hold and predict.** The latest sample available at ``t`` is the one emitted at ``t_k <= t``;
   it measured the deck at ``t_k - latency``. A steady-state Kalman filter (constant-acceleration model,
   :func:`track`) estimates each channel's value, rate and acceleration at the samples, and the channel is
   predicted to ``t + lead``: ``x(t) = x_k + v_k tau + a_k tau^2 / 2``, ``tau = t - t_k + latency + lead``.
   (Raw samples with a least-squares slope pass each sample's noise straight to the legs: 0.02 deg of
   MRU noise is 1 mm of leg length at full scale, which jolts the rate reference at every update.) ``lead`` (default 0) is the optional short-horizon feed-forward that also covers the loop's own
   lag. Invalid samples (dropouts, bad status) never reach the reference: the last valid one is held.
2. **Heave washout.** The measured heave goes through a 2nd-order low-pass (MRU heave noise) and a
   2nd-order high-pass ``s^2 / (s^2 + 2 zeta w_c s + w_c^2)`` (washout): slow drift and offsets are not
   compensated, so the legs stay inside their stroke. Both run at the MRU rate (``scipy.signal.lfilter``,
   bilinear transform).
3. **Exact levelling.** With ``R_WB = Rx(roll) Ry(pitch) Rz(yaw)`` the top is level when its normal is
   vertical: ``R_WB R_BP e_z = e_z``. Any ``R_BP = Rx(a) Ry(b) Rz(g)`` with ``(a, b) = rpy(R_WB^T)[:2]``
   does it, whatever the parasitic ``g`` of the mechanism (``Rz`` leaves ``e_z`` alone), so the solution is
   exact, with no small-angle approximation. The base-frame height ``z`` makes the platform centre's height
   in W above the base origin equal ``z_home - heave_gain * hp(heave)``:
   ``R20 x + R21 y + R22 z = dz_W``, with the parasitic ``x, y`` of the exact IK by fixed-point iteration
   (three passes: machine precision).
4. **Speed limit.** With ``leg_speed_max_m_s`` the heave command is rate-limited (a sequential limiter on
   the nodes) so that the levelling motion plus the heave keep every leg within that speed; levelling
   keeps priority, heave gives way (``FLAG_SPEED_LIMITED``).
5. **Soft limits.** The stroke ``[leg_min, leg_max]`` (hard) shrinks by ``soft_margin_m`` (soft) and again by
   ``warn_margin_m`` (pre-warning). Where a leg would leave the soft band, the heave command gives way first
   (``z`` clamped to the interval where every leg fits, by linearised Newton steps on the exact IK); if the
   attitude alone does not fit, the levelling tilt is scaled down until it does (bisection). Flags per step
   record the pre-warning, the heave clamp and the attitude limit.
6. **Rates and accelerations.** Steps 1-4 run on nodes every ``node_period_s`` (4 ms) at ``t`` and ``t +- h``
   on the *same* prediction line, which gives each node's leg rates by central differences; a cubic Hermite
   spline through the nodes' lengths and rates gives the control-rate positions, velocities and
   accelerations, continuous in position and velocity (no spikes at the MRU updates). The height limit
   is a smooth knee (:func:`_softclip`), so it keeps the velocity continuous too.

Everything is vectorised over the control steps (numba IK underneath); no Python loop over samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.lib.stride_tricks import sliding_window_view

from helideck.errors import ParameterError, check_finite, check_positive
from helideck.kinematics.exact import ExactKinematics
from helideck.kinematics.rotations import matrix_to_rpy, rpy_to_matrix

__all__ = ["CompensationSpec", "CompensationReference", "compensation_reference", "level_pose",
           "FLAG_WARN", "FLAG_HEAVE_LIMITED", "FLAG_ATTITUDE_LIMITED", "FLAG_STALE",
           "FLAG_SPEED_LIMITED", "OnlineCompensator", "tracker_gains"]

#: Per-step flags of :class:`CompensationReference` (bit mask).
FLAG_WARN = 1  #: a leg is inside the pre-warning band
FLAG_HEAVE_LIMITED = 2  #: the heave command was clamped to keep the legs inside the soft limits
FLAG_ATTITUDE_LIMITED = 4  #: even the levelling tilt did not fit: it was scaled down
FLAG_STALE = 8  #: no valid MRU sample yet, or the latest valid one is older than ``stale_s``
FLAG_SPEED_LIMITED = 16  #: the heave command was rate-limited to keep every leg within its speed


@dataclass(frozen=True)
class CompensationSpec:
    """Settings of the compensation reference (SI, radians).

    Attributes
    ----------
    heave : bool
        Compensate heave (through the washout) or only level the top.
    heave_gain : float
        Fraction of the washed-out heave compensated, in [0, 1].
    washout_omega_rad_s, washout_zeta : float
        Corner and damping of the 2nd-order high-pass on the heave (default 0.1 rad/s, 0.707: periods
        longer than about a minute are not compensated).
    heave_lowpass_hz : float
        2nd-order Butterworth low-pass on the measured heave against MRU noise (default 2 Hz; 0 = off).
    latency_s : float
        The MRU's latency to compensate (the age of a sample when it is emitted).
    lead_s : float
        Extra prediction horizon [s] (feed-forward from the short-horizon prediction; 0 = none).
    rate_window : int
        MRU samples in the least-squares slope (>= 2).
    soft_margin_m, warn_margin_m : float
        Soft limit inside each end of the stroke, and the pre-warning band inside the soft limit [m].
    stale_s : float
        A valid sample older than this is stale: the reference holds, flagged (the supervisor of the
        runtime acts on it).
    leg_speed_max_m_s : float, optional
        Leg speed the heave compensation may use: the heave command is rate-limited so that levelling plus
        heave keep every leg within it (levelling has priority; None = no limit).
    tracker : bool
        Estimate each channel's value, rate and acceleration with a steady-state Kalman filter
        (:func:`track`; default) and predict with ``x + v tau + a tau^2 / 2``; False: the raw sample and
        a least-squares slope over ``rate_window`` samples.
    tracker_omega_rad_s, angle_noise_rad, heave_noise_m : float
        The tracker's model: jerk ``~ omega^3 std(x)`` per channel, and the MRU's measurement noise.
    knee_m : float
        Width of the smooth knee with which the height approaches its limit [m].
    node_period_s : float, optional
        The pipeline runs on nodes this far apart; a cubic Hermite through the nodes' lengths and rates
        gives the control-rate reference (default: the MRU period, one node per sample, so that each
        correction of the prediction at an MRU update is spread over one period).
    """

    heave: bool = True
    heave_gain: float = 1.0
    washout_omega_rad_s: float = 0.1
    washout_zeta: float = 1.0 / math.sqrt(2.0)
    heave_lowpass_hz: float = 2.0
    latency_s: float = 0.005
    lead_s: float = 0.0
    rate_window: int = 4
    soft_margin_m: float = 0.01
    warn_margin_m: float = 0.02
    stale_s: float = 0.25
    knee_m: float = 0.05
    node_period_s: float | None = None
    tracker: bool = True
    leg_speed_max_m_s: float | None = None
    tracker_omega_rad_s: float = 1.5
    angle_noise_rad: float = math.radians(0.02)
    heave_noise_m: float = 0.05

    def __post_init__(self) -> None:
        if not 0.0 <= check_finite("heave_gain", self.heave_gain) <= 1.0:
            raise ParameterError("heave_gain", self.heave_gain, "within [0, 1]")
        check_positive("washout_omega_rad_s", self.washout_omega_rad_s)
        check_positive("washout_zeta", self.washout_zeta)
        check_positive("heave_lowpass_hz", self.heave_lowpass_hz, strict=False)
        check_positive("latency_s", self.latency_s, strict=False)
        check_positive("lead_s", self.lead_s, strict=False)
        if self.lead_s > 1.0:
            raise ParameterError("lead_s", self.lead_s, "<= 1 s (a short-horizon prediction)")
        if int(self.rate_window) != self.rate_window or self.rate_window < 2:
            raise ParameterError("rate_window", self.rate_window, "an integer >= 2")
        check_positive("soft_margin_m", self.soft_margin_m, strict=False)
        check_positive("warn_margin_m", self.warn_margin_m, strict=False)
        check_positive("stale_s", self.stale_s)
        check_positive("knee_m", self.knee_m)
        if self.leg_speed_max_m_s is not None:
            check_positive("leg_speed_max_m_s", self.leg_speed_max_m_s)
        if self.node_period_s is not None:
            check_positive("node_period_s", self.node_period_s)


@dataclass
class CompensationReference:
    """Output of :func:`compensation_reference`, per control step.

    Attributes
    ----------
    ref : (N, 3, 3) leg ``[position, velocity, acceleration] x leg`` (the engines' reference layout)
    q_B : (N, 3) commanded base-frame ``(z, roll, pitch)`` of the platform
    deck_rpy : (N, 3) the predicted deck attitude used [rad]
    heave_cmd_m : (N,) the heave the platform takes out (washed-out, clamped) [m]
    flags : (N,) bit mask of ``FLAG_*``
    soft_limits_m, warn_limits_m : (2,) the leg-length bands [m]
    """

    ref: np.ndarray
    q_B: np.ndarray
    deck_rpy: np.ndarray
    heave_cmd_m: np.ndarray
    flags: np.ndarray
    soft_limits_m: tuple[float, float]
    warn_limits_m: tuple[float, float]


# ------------------------------------------------------------------ filters at the MRU rate
def _lowpass(x: np.ndarray, fs: float, fc: float) -> np.ndarray:
    from scipy.signal import butter, lfilter, lfilter_zi

    if fc <= 0.0 or fc >= 0.5 * fs:
        return x.copy()
    b, a = butter(2, fc, btype="low", fs=fs)
    return lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])[0]


def _washout(x: np.ndarray, fs: float, w_c: float, zeta: float) -> np.ndarray:
    """``s^2 / (s^2 + 2 zeta w_c s + w_c^2)`` by the bilinear transform (prewarped at w_c); starts at rest
    on ``x[0]`` (the output starts at 0)."""
    from scipy.signal import bilinear, lfilter

    T = 1.0 / fs
    wp = 2.0 / T * math.tan(w_c * T / 2.0)  # prewarp: the corner lands exactly on w_c
    b, a = bilinear([1.0, 0.0, 0.0], [1.0, 2.0 * zeta * wp, wp * wp], fs=fs)
    return lfilter(b, a, x - x[0])


@njit(cache=True)
def _track_kernel(y, F, K, out):  # pragma: no cover - numba
    """Steady-state Kalman filter of a constant-acceleration model: out[k] = (p, v, a) after sample k."""
    x0 = y[0]
    x1 = 0.0
    x2 = 0.0
    for k in range(y.shape[0]):
        # predict
        p = F[0, 0] * x0 + F[0, 1] * x1 + F[0, 2] * x2
        v = F[1, 1] * x1 + F[1, 2] * x2
        a = x2
        if k == 0:
            p, v, a = y[0], 0.0, 0.0
        e = y[k] - p
        x0 = p + K[0] * e
        x1 = v + K[1] * e
        x2 = a + K[2] * e
        out[k, 0] = x0
        out[k, 1] = x1
        out[k, 2] = x2


def tracker_gains(T: float, sigma_meas: float, jerk_std: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition ``F`` (3, 3) and steady-state Kalman gain ``K`` (3,) of :func:`track` for sample period ``T``."""
    from scipy.linalg import solve_discrete_are

    F = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    G = np.array([[T ** 3 / 6.0], [0.5 * T * T], [T]])
    Q = (jerk_std ** 2) * (G @ G.T) + 1e-30 * np.eye(3)
    H = np.array([[1.0, 0.0, 0.0]])
    R = np.array([[max(sigma_meas, 1e-12) ** 2]])
    P = solve_discrete_are(F.T, H.T, Q, R)  # a priori covariance
    K = (P @ H.T / (H @ P @ H.T + R)).ravel()
    return F, K


def track(t: np.ndarray, y: np.ndarray, sigma_meas: float, jerk_std: float) -> np.ndarray:
    """Position, rate and acceleration (M, 3) of a sampled channel by a steady-state Kalman filter.

    Model: constant acceleration driven by white jerk (discrete, ``Q = q G G^T``, ``G = (T^3/6, T^2/2, T)``,
    ``q = jerk_std^2``), measurement noise ``sigma_meas`` (the MRU's). The gain comes from the discrete
    algebraic Riccati equation (``scipy.linalg.solve_discrete_are``). Written by hand (a 3-state loop in
    numba) because the filter must run causally sample by sample as it will in the runtime, and
    scipy.signal offers no steady-state kinematic tracker.
    """
    T = float(np.median(np.diff(t)))
    F, K = tracker_gains(T, sigma_meas, jerk_std)
    out = np.empty((y.size, 3))
    _track_kernel(np.ascontiguousarray(y, float), F, K, out)
    return out


def _ls_slope(t: np.ndarray, x: np.ndarray, w: int) -> np.ndarray:
    """Slope of the least-squares line through the last ``w`` samples at every sample (fewer at the start)."""
    n = x.size
    s = np.zeros(n)
    if n < 2:
        return s
    if n >= w:
        tw = sliding_window_view(t, w)
        xw = sliding_window_view(x, w)
        tc = tw - tw.mean(axis=1, keepdims=True)
        s[w - 1:] = (tc * (xw - xw.mean(axis=1, keepdims=True))).sum(axis=1) / (tc * tc).sum(axis=1)
    for k in range(1, min(w - 1, n)):  # the first w-2 samples: shorter windows (at most w-2 iterations)
        tt, xx = t[:k + 1], x[:k + 1]
        tc = tt - tt.mean()
        s[k] = (tc * (xx - xx.mean())).sum() / (tc * tc).sum()
    return s


# ------------------------------------------------------------------ levelling
def _solve_z(kin: ExactKinematics, q: np.ndarray, R: np.ndarray, dz_W: np.ndarray, iterations: int = 3):
    q[:, 0] = dz_W / R[:, 2, 2]
    for _ in range(iterations):
        res = kin.ik_batch(q)
        xy = np.where(np.isfinite(res.pose[:, :2]), res.pose[:, :2], 0.0)
        q[:, 0] = (dz_W - R[:, 2, 0] * xy[:, 0] - R[:, 2, 1] * xy[:, 1]) / R[:, 2, 2]
    return kin.ik_batch(q)


def level_pose(kin: ExactKinematics, deck_rpy: np.ndarray, dz_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame ``(z, roll, pitch)`` (N, 3) and leg lengths (N, 3) that keep the top level with its centre
    ``dz_W`` above the base origin in W, for deck attitudes ``deck_rpy`` (N, 3). No limits applied."""
    R = rpy_to_matrix(deck_rpy[:, 0], deck_rpy[:, 1], deck_rpy[:, 2])
    ang = matrix_to_rpy(np.swapaxes(R, 1, 2))
    q = np.empty((deck_rpy.shape[0], 3))
    q[:, 1:] = ang[:, :2]
    res = _solve_z(kin, q, R, np.asarray(dz_W, float))
    return q, res.lengths


def _softclip(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Identity inside ``[lo + w, hi - w]``, a tanh knee of width ``w`` up to each bound: continuous with a
    continuous first derivative, so the clamped reference keeps a continuous velocity."""
    u, l = hi - w, lo + w
    y = x.copy()
    a = x > u
    y[a] = u[a] + w[a] * np.tanh((x[a] - u[a]) / w[a])
    b = x < l
    y[b] = l[b] - w[b] * np.tanh((l[b] - x[b]) / w[b])
    return y


def _z_interval(kin: ExactKinematics, q: np.ndarray, lo: float, hi: float, iterations: int = 2):
    """The base-frame heights ``[z_lo, z_hi]`` at which every leg is within ``[lo, hi]``, at each row's
    attitude: Newton steps on the exact IK (the legs are nearly linear in ``z``)."""
    dz = 1e-4
    qz = q.copy()
    for _ in range(iterations):
        L0 = kin.ik_batch(qz).lengths
        qd = qz.copy()
        qd[:, 0] += dz
        g = (kin.ik_batch(qd).lengths - L0) / dz  # dL_i/dz > 0 for a 3-RPS above its base
        g = np.where(np.abs(g) < 1e-9, 1e-9, g)
        a = qz[:, :1] + (lo - L0) / g
        b = qz[:, :1] + (hi - L0) / g
        z_lo = np.minimum(a, b).max(axis=1)
        z_hi = np.maximum(a, b).min(axis=1)
        qz[:, 0] = np.where(z_lo <= z_hi, np.clip(q[:, 0], z_lo, z_hi), 0.5 * (z_lo + z_hi))
    return z_lo, z_hi


def _limit(kin: ExactKinematics, q: np.ndarray, lo: float, hi: float, knee_m: float):
    """Keep every leg within [lo, hi]: the height gives way first (smoothly, :func:`_softclip`), then, if
    the attitude alone does not fit, the tilt is scaled down. Returns q, L, flags."""
    n = q.shape[0]
    flags = np.zeros(n, np.int64)
    z_lo, z_hi = _z_interval(kin, q, lo, hi)
    span = z_hi - z_lo
    w = np.clip(0.25 * span, 1e-6, knee_m)
    fits = span > 2e-6
    q = q.copy()
    z_des = q[:, 0].copy()
    q[fits, 0] = _softclip(z_des[fits], z_lo[fits], z_hi[fits], w[fits])
    flags[np.abs(q[:, 0] - z_des) > 1e-6] |= FLAG_HEAVE_LIMITED
    L = kin.ik_batch(q).lengths
    bad = ~np.all((L >= lo - 1e-9) & (L <= hi + 1e-9), axis=1)
    if bad.any():  # the attitude alone does not fit: scale the tilt down (bisection on the factor)
        jb = np.flatnonzero(bad)
        base = q[jb].copy()
        z_mid = np.where(np.isfinite(z_lo[jb] + z_hi[jb]), 0.5 * (z_lo[jb] + z_hi[jb]), base[:, 0])
        s_lo, s_hi = np.zeros(jb.size), np.ones(jb.size)
        for _ in range(30):
            s = 0.5 * (s_lo + s_hi)
            qq = np.column_stack([z_mid, s * base[:, 1], s * base[:, 2]])
            zl, zh = _z_interval(kin, qq, lo, hi)
            qq[:, 0] = np.clip(z_mid, zl, zh)
            Lq = kin.ik_batch(qq).lengths
            fit = np.all((Lq >= lo) & (Lq <= hi), axis=1)
            s_lo = np.where(fit, s, s_lo)
            s_hi = np.where(fit, s_hi, s)
        qq = np.column_stack([z_mid, s_lo * base[:, 1], s_lo * base[:, 2]])
        zl, zh = _z_interval(kin, qq, lo, hi)
        qq[:, 0] = np.clip(z_mid, zl, zh)
        q[jb] = qq
        flags[jb] |= FLAG_ATTITUDE_LIMITED | FLAG_HEAVE_LIMITED
        L[jb] = kin.ik_batch(qq).lengths
    return q, L, flags


@njit(cache=True)
def _rate_limit_kernel(c_des, t, lo, hi, out):  # pragma: no cover - numba
    """``out[k] = out[k-1] + clip(c_des[k] - out[k-1], lo[k] dt, hi[k] dt)``: a sequential rate limiter."""
    out[0] = c_des[0]
    for k in range(1, c_des.shape[0]):
        d = t[k] - t[k - 1]
        step = c_des[k] - out[k - 1]
        a = lo[k] * d
        b = hi[k] * d
        if a > b:  # no heave rate keeps every leg inside its speed: hold the heave command
            a = 0.0
            b = 0.0
        out[k] = out[k - 1] + min(max(step, a), b)


def _speed_limited_heave(kin, predict, c_des, tn, z_home, h, v_max):
    """The heave command, rate-limited so that no leg exceeds ``v_max`` (the attitude keeps priority).

    Leg rates are ``v_i = v_att_i - g_i c'`` with ``v_att`` the rates of the levelling motion alone and
    ``g_i = -dL_i / dc`` (lowering the platform by ``c`` shortens the legs); ``|v_i| <= v_max`` bounds ``c'``
    to ``[(v_att_i - v_max) / g_i, (v_att_i + v_max) / g_i]`` (for ``g_i > 0``), intersected over the legs.
    """
    xs = [predict(o) for o in (-h, 0.0, h)]
    La = [level_pose(kin, x[:, :3], np.full(x.shape[0], z_home) - c_des)[1] for x in xs]
    v_lev = (La[2] - La[0]) / (2.0 * h)  # the levelling rates alone (the heave held at c_des over +-h)
    dc = 1e-3
    Lp = level_pose(kin, xs[1][:, :3], z_home - c_des - dc)[1]
    g = (La[1] - Lp) / dc  # -dL/dc > 0
    g = np.where(np.abs(g) < 1e-6, 1e-6, g)
    a = (v_lev - v_max) / g
    b = (v_lev + v_max) / g
    lo = np.minimum(a, b).max(axis=1)
    hi = np.maximum(a, b).min(axis=1)
    c = np.empty_like(c_des)
    _rate_limit_kernel(np.ascontiguousarray(c_des), np.ascontiguousarray(tn), np.ascontiguousarray(lo),
                       np.ascontiguousarray(hi), c)
    rate = np.gradient(c, tn) if tn.size > 1 else np.zeros_like(c)
    limited = np.abs(c - c_des) > 1e-4
    return c, rate, limited


# ------------------------------------------------------------------ the reference
def compensation_reference(
    kin: ExactKinematics, t: np.ndarray, mru_t: np.ndarray, mru: np.ndarray, mru_valid: np.ndarray,
    spec: CompensationSpec = CompensationSpec(), *, jerk_std: tuple | None = None,
) -> CompensationReference:
    """Leg references that level the top and wash out heave, from MRU samples.

    Parameters
    ----------
    kin : ExactKinematics of the design
    t : (N,) control times [s], uniform step
    mru_t : (M,) emission times of the MRU samples [s], increasing
    mru : (M, 4) measured deck roll, pitch [rad], heave [m], yaw [rad] (project convention); NaN where invalid
    mru_valid : (M,) bool, the samples that may drive the controller
    spec : CompensationSpec
    jerk_std : (4,) optional
        The trackers' jerk levels (roll, pitch, yaw, heave); default ``tracker_omega^3 std(channel)``
        over the whole record (the runtime's :class:`OnlineCompensator` estimates them causally).
    """
    t = np.ascontiguousarray(t, float)
    mru_t = np.ascontiguousarray(mru_t, float)
    y = np.array(mru, dtype=float)
    valid = np.asarray(mru_valid, bool)
    if t.ndim != 1 or t.size < 3:
        raise ParameterError("t.shape", t.shape, "(N >= 3,)")
    dt = float(t[1] - t[0])
    if not np.all(np.isfinite(t)) or dt <= 0:
        raise ParameterError("t", "not increasing", "uniform increasing control times")
    if y.ndim != 2 or y.shape[1] != 4 or y.shape[0] != mru_t.size or valid.shape != mru_t.shape:
        raise ParameterError("mru.shape", y.shape, f"({mru_t.size}, 4) matching mru_t and mru_valid")
    if mru_t.size < 2 or np.any(np.diff(mru_t) <= 0):
        raise ParameterError("mru_t", "not increasing", "at least 2 strictly increasing sample times")
    if not valid.any():
        raise ParameterError("mru_valid", "no valid sample", "at least one valid MRU sample")
    valid = valid & np.all(np.isfinite(y), axis=1)
    # hold the last valid sample (forward fill; before the first valid one, the first valid one)
    last = np.where(valid, np.arange(valid.size), -1)
    last = np.maximum.accumulate(last)
    first = int(np.flatnonzero(valid)[0])
    src = np.where(last < 0, first, last)
    yh = y[src]
    th = mru_t[src]  # time of the sample actually held
    fs = 1.0 / float(np.median(np.diff(mru_t)))

    heave = _lowpass(yh[:, 2], fs, spec.heave_lowpass_hz)
    hp = _washout(heave, fs, spec.washout_omega_rad_s, spec.washout_zeta) if spec.heave else np.zeros_like(heave)
    # the low-pass delays the heave by its group delay at low frequency, sqrt(2) / w_c for a 2nd-order
    # Butterworth: the heave channel is predicted that much further ahead (first-order lag compensation)
    heave_delay = (math.sqrt(2.0) / (2.0 * math.pi * spec.heave_lowpass_hz)
                   if 0.0 < spec.heave_lowpass_hz < 0.5 * fs else 0.0)
    yaw = np.unwrap(yh[:, 3])
    chans = np.column_stack([yh[:, 0], yh[:, 1], yaw, hp])
    curv = np.zeros_like(chans)
    if spec.tracker:
        # steady-state Kalman trackers: jerk level from each channel's own spread at the tracker's
        # reference frequency (ship motion: jerk ~ w^3 x)
        sig = (spec.angle_noise_rad, spec.angle_noise_rad, spec.angle_noise_rad, spec.heave_noise_m)
        slope = np.empty_like(chans)
        for c in range(4):
            jerk = (spec.tracker_omega_rad_s ** 3 * max(float(np.std(chans[:, c])), 1e-9) if jerk_std is None
                    else float(jerk_std[c]))
            tr = track(th, chans[:, c], sig[c], jerk)
            chans[:, c], slope[:, c], curv[:, c] = tr[:, 0], tr[:, 1], tr[:, 2]
    else:
        w = int(spec.rate_window)
        slope = np.column_stack([_ls_slope(th, chans[:, c], w) for c in range(4)])
    held = src != np.arange(src.size)
    slope[held] = 0.0  # a held sample is not extrapolated: hold it flat
    curv[held] = 0.0

    # the sample in force at every control time (available at its emission time)
    k = np.searchsorted(mru_t, t, side="right") - 1
    stale = (k < 0)
    k = np.clip(k, 0, mru_t.size - 1)
    age = t - th[k]
    stale |= age > spec.stale_s + spec.latency_s
    flags = np.where(stale, FLAG_STALE, 0).astype(np.int64)
    z_home = kin.home().pose[2]
    lim = kin.design.limits
    soft = (lim.leg_min_m + spec.soft_margin_m, lim.leg_max_m - spec.soft_margin_m)
    warn = (soft[0] + spec.warn_margin_m, soft[1] - spec.warn_margin_m)
    if not (soft[0] < soft[1] and warn[0] < warn[1]):
        raise ParameterError("soft_margin_m + warn_margin_m", spec.soft_margin_m + spec.warn_margin_m,
                             f"< half the stroke ({0.5 * (lim.leg_max_m - lim.leg_min_m):.4g} m)")

    # evaluate the pipeline on nodes every `node_every` control steps, at t and t +- h on the same
    # prediction line; a cubic Hermite through (L, dL/dt) gives the control-rate reference, C1 in time
    n = t.size
    node_period = spec.node_period_s if spec.node_period_s is not None else 1.0 / fs
    m = max(1, int(round(node_period / dt)))
    nodes = np.unique(np.r_[np.arange(0, n, m), n - 1])
    tn, kn, agen, stn = t[nodes], k[nodes], age[nodes], stale[nodes]
    hstep = 1e-3
    L3 = np.empty((3, nodes.size, 3))
    flags_n = np.zeros(nodes.size, np.int64)

    def predict(off: float) -> np.ndarray:
        tau = np.where(stn, 0.0, agen + off + spec.latency_s + spec.lead_s)
        tau4 = np.column_stack([tau, tau, tau, np.where(stn, 0.0, tau + heave_delay)])
        return chans[kn] + slope[kn] * tau4 + 0.5 * curv[kn] * tau4 * tau4

    c_des = spec.heave_gain * predict(0.0)[:, 3]  # the heave the platform should take out, at the nodes
    c_rate = np.zeros(nodes.size)
    if spec.leg_speed_max_m_s is not None and spec.heave and spec.heave_gain > 0:
        c_cmd, c_rate, limited = _speed_limited_heave(kin, predict, c_des, tn, z_home, hstep, spec.leg_speed_max_m_s)
        flags_n[limited] |= FLAG_SPEED_LIMITED
    else:
        c_cmd = c_des
        c_rate = np.gradient(c_des, tn) if nodes.size > 1 else c_rate
    for j, off in enumerate((-hstep, 0.0, hstep)):
        x = predict(off)
        deck = x[:, :3]
        q, L = level_pose(kin, deck, z_home - (c_cmd + c_rate * off))
        if not np.all(np.isfinite(L)):
            kb = int(nodes[np.flatnonzero(~np.all(np.isfinite(L), axis=1))[0]])
            raise ParameterError("deck motion", f"sample {kb} (t = {t[kb]:.4g} s)", "a pose with an exact IK",
                                 "the compensation needs a pose the mechanism cannot assemble")
        q, L, fl = _limit(kin, q, soft[0], soft[1], spec.knee_m)
        L3[j] = L
        if j == 1:
            flags_n |= fl
            qn, deckn = q, deck
    vn = (L3[2] - L3[0]) / (2.0 * hstep)
    from scipy.interpolate import CubicHermiteSpline

    if nodes.size >= 2:
        sp = CubicHermiteSpline(tn, L3[1], vn, axis=0)
        Lm, v, a = sp(t), sp(t, 1), sp(t, 2)
        q_mid = np.column_stack([np.interp(t, tn, qn[:, c]) for c in range(3)])
        deck_mid = np.column_stack([np.interp(t, tn, deckn[:, c]) for c in range(3)])
    else:  # pragma: no cover - n >= 3 always gives two nodes
        Lm, v, a, q_mid, deck_mid = L3[1], vn, np.zeros_like(vn), qn, deckn
    # flags: a node's flags hold until the next node
    seg = np.searchsorted(nodes, np.arange(n), side="right") - 1
    flags |= flags_n[seg]
    flags |= np.where(np.any((Lm < warn[0]) | (Lm > warn[1]), axis=1), FLAG_WARN, 0)
    pose = kin.ik_batch(q_mid).pose
    R = rpy_to_matrix(deck_mid[:, 0], deck_mid[:, 1], deck_mid[:, 2])
    heave_cmd = z_home - (R[:, 2, 0] * pose[:, 0] + R[:, 2, 1] * pose[:, 1] + R[:, 2, 2] * pose[:, 2])
    ref = np.ascontiguousarray(np.stack([Lm, v, a], axis=1))
    return CompensationReference(ref=ref, q_B=q_mid, deck_rpy=deck_mid, heave_cmd_m=heave_cmd, flags=flags,
                                 soft_limits_m=soft, warn_limits_m=warn)


# ------------------------------------------------------------------ the same pipeline, causal, one sample at a time
class OnlineCompensator:
    """:func:`compensation_reference` for the runtime: the same pipeline, fed one MRU sample at a time.

    :meth:`update` takes every classified MRU sample as it arrives (an invalid one is replaced by the
    last valid one and held flat, as the batch pipeline does); :meth:`node` evaluates the prediction,
    washout, levelling, speed limit and soft limits at a time ``t`` (the runtime calls it once per MRU
    sample, the batch pipeline's nodes); :meth:`reference` gives the control-rate legs by extrapolating
    the last node along its rates (causal, where the batch pipeline interpolates between nodes with a
    cubic Hermite).

    Differences from the batch pipeline, all from causality: the trackers' jerk levels are estimated
    from the channels' running spread (exponentially weighted over ``spread_tau_s``, the gains refreshed
    every ``gain_every`` samples) unless ``jerk_std`` fixes them; between nodes the reference is
    extrapolated, not interpolated. With ``jerk_std`` fixed, the node values equal the batch pipeline's
    at the same times to round-off (``tests/test_online_compensation.py``).

    Parameters
    ----------
    kin : ExactKinematics of the design
    spec : CompensationSpec
    mru_rate_hz : float
        The MRU's nominal rate (the filters and trackers are discretised at it).
    jerk_std : (4,) optional
        Fixed jerk levels (roll, pitch, yaw, heave); default: estimated online.
    """

    def __init__(self, kin: ExactKinematics, spec: CompensationSpec, mru_rate_hz: float, *,
                 jerk_std: tuple | None = None, spread_tau_s: float = 60.0, gain_every: int = 50) -> None:
        from scipy.signal import bilinear, butter

        self.kin, self.spec = kin, spec
        self.fs = check_positive("mru_rate_hz", mru_rate_hz)
        T = 1.0 / self.fs
        self.T = T
        self._lp = None
        if 0.0 < spec.heave_lowpass_hz < 0.5 * self.fs:
            self._lp = butter(2, spec.heave_lowpass_hz, btype="low", fs=self.fs)
            self.heave_delay = math.sqrt(2.0) / (2.0 * math.pi * spec.heave_lowpass_hz)
        else:
            self.heave_delay = 0.0
        wp = 2.0 / T * math.tan(spec.washout_omega_rad_s * T / 2.0)
        self._wo = bilinear([1.0, 0.0, 0.0], [1.0, 2.0 * spec.washout_zeta * wp, wp * wp], fs=self.fs)
        self._sig = np.array([spec.angle_noise_rad, spec.angle_noise_rad, spec.angle_noise_rad, spec.heave_noise_m])
        self._jerk_fixed = None if jerk_std is None else np.asarray(jerk_std, float)
        if self._jerk_fixed is not None and (self._jerk_fixed.shape != (4,) or not np.all(self._jerk_fixed > 0)):
            raise ParameterError("jerk_std", jerk_std, "4 positive values (roll, pitch, yaw, heave)")
        self._alpha = 1.0 - math.exp(-T / check_positive("spread_tau_s", spread_tau_s))
        if self._jerk_fixed is None:
            self._lam_grid = np.log(np.logspace(-12, 6, 37))
            Ks = [tracker_gains(T, 1.0, float(lam) / T ** 3)[1] for lam in np.exp(self._lam_grid)]
            self._logK = np.log(np.array([[k[0], k[1] * T, k[2] * T * T] for k in Ks]))
            self._F_unit = tracker_gains(T, 1.0, 1.0)[0]
        self._gain_every = int(gain_every)
        lim = kin.design.limits
        self.z_home = float(kin.home().pose[2])
        self.soft = (lim.leg_min_m + spec.soft_margin_m, lim.leg_max_m - spec.soft_margin_m)
        self.warn = (self.soft[0] + spec.warn_margin_m, self.soft[1] - spec.warn_margin_m)
        if not (self.soft[0] < self.soft[1] and self.warn[0] < self.warn[1]):
            raise ParameterError("soft_margin_m + warn_margin_m", spec.soft_margin_m + spec.warn_margin_m,
                                 f"< half the stroke ({0.5 * (lim.leg_max_m - lim.leg_min_m):.4g} m)")
        self.reset()

    def reset(self) -> None:
        """Forget every sample (the filters restart on the next valid one)."""
        self.n = 0
        self._raw = None  # last valid raw (roll, pitch, heave, yaw)
        self._t = -math.inf  # time of the sample in force (the last one fed, valid or held)
        self._held = True
        self._x = np.zeros((4, 3))  # tracker states per channel (value, rate, acceleration)
        self._F = self._K = None
        self._mean = np.zeros(4)
        self._var = np.zeros(4)
        self._lp_zi = None
        self._wo_zi = None
        self._h0 = 0.0
        self._yaw_prev = 0.0
        self._yaw_off = 0.0
        self._c_prev: tuple[float, float] | None = None
        self.last_node: tuple | None = None

    # -------------------------------------------------------------------------------- samples
    def _gains(self) -> list:
        if self._jerk_fixed is not None:
            return [tracker_gains(self.T, float(self._sig[c]), float(self._jerk_fixed[c])) for c in range(4)]
        # a channel's spread at the tracker's reference frequency (the batch pipeline uses the whole
        # record's std), from the running variance
        sd = np.maximum(np.sqrt(np.maximum(self._var, 0.0)), 1e-9)
        jerk = self.spec.tracker_omega_rad_s ** 3 * sd
        # the steady-state gain depends on lambda = jerk T^3 / sigma only (K0, K1 T, K2 T^2): interpolated
        # in log-log from a table solved once (a Riccati solve per channel every second took ~30 ms of the
        # control loop's time on a busy 2-core machine)
        lam = np.log(np.clip(jerk * self.T ** 3 / self._sig, 1e-12, 1e6))
        F = self._F_unit
        out = []
        for c in range(4):
            kk = np.exp([np.interp(lam[c], self._lam_grid, self._logK[:, j]) for j in range(3)])
            out.append((F, np.array([kk[0], kk[1] / self.T, kk[2] / self.T ** 2])))
        return out

    def update(self, t_s: float, roll: float, pitch: float, heave: float, yaw: float, valid: bool = True) -> None:
        """Feed one MRU sample received at ``t_s`` (monotonic [s]); ``valid`` False: hold the last valid one."""
        from scipy.signal import lfilter, lfilter_zi

        raw = (float(roll), float(pitch), float(heave), float(yaw))
        ok = bool(valid) and all(map(math.isfinite, raw))
        if not ok:
            if self._raw is None:
                return  # nothing valid yet: nothing to hold
            raw = self._raw
        self._raw = raw
        self._held = not ok
        self._t = float(t_s)
        h = raw[2]
        if self._lp is not None:
            b, a = self._lp
            if self._lp_zi is None:
                self._lp_zi = lfilter_zi(b, a) * h
            y, self._lp_zi = lfilter(b, a, [h], zi=self._lp_zi)
            h = float(y[0])
        if self.spec.heave:
            b, a = self._wo
            if self._wo_zi is None:
                self._h0 = h
                self._wo_zi = np.zeros(max(len(a), len(b)) - 1)
            y, self._wo_zi = lfilter(b, a, [h - self._h0], zi=self._wo_zi)
            hp = float(y[0])
        else:
            hp = 0.0
        yaw = raw[3]
        if self.n > 0:  # unwrap
            d = yaw + self._yaw_off - self._yaw_prev
            self._yaw_off -= 2.0 * math.pi * round(d / (2.0 * math.pi))
        yaw = yaw + self._yaw_off
        self._yaw_prev = yaw
        ch = np.array([raw[0], raw[1], yaw, hp])
        # running spread (Welford-style exponential moving mean and variance)
        if self.n == 0:
            self._mean[:] = ch
        else:
            d = ch - self._mean
            self._mean += self._alpha * d
            self._var = (1.0 - self._alpha) * (self._var + self._alpha * d * d)
        if not self.spec.tracker:
            self._x[:, 0], self._x[:, 1], self._x[:, 2] = ch, 0.0, 0.0
        else:
            if self._F is None or (self._jerk_fixed is None and self.n % self._gain_every == 0):
                self._F = self._gains()
            if self.n == 0:
                self._x[:, 0], self._x[:, 1], self._x[:, 2] = ch, 0.0, 0.0
            else:
                for c in range(4):  # 4 channels x 3 states: the steady-state filter of _track_kernel
                    F, K = self._F[c]
                    x = self._x[c]
                    p = F[0, 0] * x[0] + F[0, 1] * x[1] + F[0, 2] * x[2]
                    v = F[1, 1] * x[1] + F[1, 2] * x[2]
                    e = ch[c] - p
                    x[0], x[1], x[2] = p + K[0] * e, v + K[1] * e, x[2] + K[2] * e
        self.n += 1

    @property
    def has_sample(self) -> bool:
        return self._raw is not None

    def _predict(self, t: float, off: float) -> np.ndarray:
        age = t - self._t
        stale = age > self.spec.stale_s + self.spec.latency_s
        x = self._x
        if stale:
            return x[:, 0].copy(), True
        tau = age + off + self.spec.latency_s + self.spec.lead_s
        tau4 = np.array([tau, tau, tau, tau + self.heave_delay])
        slope = np.zeros(4) if self._held else x[:, 1]
        curv = np.zeros(4) if self._held or not self.spec.tracker else x[:, 2]
        return x[:, 0] + slope * tau4 + 0.5 * curv * tau4 * tau4, False

    # -------------------------------------------------------------------------------- nodes
    def node(self, t: float) -> tuple[np.ndarray, np.ndarray, int]:
        """Leg lengths (3,), rates (3,) and flags at time ``t`` from the samples fed so far (requires one)."""
        if self._raw is None:
            raise ParameterError("MRU samples", 0, "at least one valid sample before a node")
        spec, kin, h = self.spec, self.kin, 1e-3
        flags = 0
        xs, stale = zip(*(self._predict(t, o) for o in (-h, 0.0, h)))
        if stale[1]:
            flags |= FLAG_STALE
        x0 = xs[1]
        c_des = spec.heave_gain * x0[3]
        c_rate = 0.0
        if spec.leg_speed_max_m_s is not None and spec.heave and spec.heave_gain > 0 and self._c_prev is not None \
                and t > self._c_prev[0]:
            # the batch limiter on two nodes: the previous command and this one (only the second row's
            # bounds are used, so both rows can carry this node's prediction)
            X = {o: np.vstack([x, x]) for o, x in zip((-h, 0.0, h), xs)}
            c2, _, lim = _speed_limited_heave(kin, lambda off: X[off], np.array([self._c_prev[1], c_des]),
                                              np.array([self._c_prev[0], t]), self.z_home, h, spec.leg_speed_max_m_s)
            c_cmd, c_rate = float(c2[1]), float((c2[1] - c2[0]) / (t - self._c_prev[0]))
            if lim[1]:
                flags |= FLAG_SPEED_LIMITED
        else:
            c_cmd = c_des
            if self._c_prev is not None and t > self._c_prev[0]:
                c_rate = (c_des - self._c_prev[1]) / (t - self._c_prev[0])
        self._c_prev = (t, c_cmd)
        # the three prediction offsets as three rows of one vectorised call (row-independent functions)
        X = np.vstack(xs)
        dz = self.z_home - (c_cmd + c_rate * np.array([-h, 0.0, h]))
        q, L = level_pose(kin, X[:, :3], dz)
        if not np.all(np.isfinite(L)):
            raise ParameterError("deck motion", f"t = {t:.4g} s", "a pose with an exact IK",
                                 "the compensation needs a pose the mechanism cannot assemble")
        q, L3, fl = _limit(kin, q, self.soft[0], self.soft[1], spec.knee_m)
        flags |= int(fl[1])
        q0 = q[1]
        v = (L3[2] - L3[0]) / (2.0 * h)
        if np.any((L3[1] < self.warn[0]) | (L3[1] > self.warn[1])):
            flags |= FLAG_WARN
        self.last_node = (float(t), L3[1].copy(), v, flags, q0, x0[:3].copy())
        return L3[1].copy(), v, flags

    def reference(self, t: float, horizon_s: float | None = None) -> tuple[np.ndarray, np.ndarray, int]:
        """The control-rate reference at ``t``: the last node extrapolated along its rates (at most
        ``horizon_s``, default two MRU periods, past the node: then it holds), within the soft band: a
        leg the extrapolation would carry past a soft limit stops on it (its rate 0). Unclamped, a leg
        moving towards a limit while another held the heave on it passed the limit by up to 7 mm between
        two MRU samples (tests/test_sea_beyond_capacity.py, issue 15)."""
        if self.last_node is None:
            raise ParameterError("nodes", 0, "a node before a reference")
        tn, L, v, flags, _, _ = self.last_node
        dt = min(max(t - tn, 0.0), 2.0 * self.T if horizon_s is None else horizon_s)
        L_ext = L + v * dt
        out = (L_ext < self.soft[0]) | (L_ext > self.soft[1])
        if out.any():
            return np.clip(L_ext, self.soft[0], self.soft[1]), np.where(out, 0.0, v), flags
        return L_ext, v.copy(), flags
