"""Six-DOF motion of the helideck on a ship in irregular waves.

The ship's motion at its centre of gravity G comes from a wave spectrum and the ship's RAOs; the
helideck reference point D (the centre of the robot's base, under the landing deck) rides on it through a
lever arm ``r_GD_S`` fixed in the ship frame S:

    p_WD = p_WG + R_WS r_GD_S
    v_WD = v_WG + w_W x (R_WS r_GD_S)
    a_WD = a_WG + dw_W x (R_WS r_GD_S) + w_W x (w_W x (R_WS r_GD_S))

with ``R_WS = Rx(roll) Ry(pitch) Rz(yaw)`` (the project's order, ``docs/conventions.md``), the world angular
velocity ``w_W = E(roll, pitch) [roll', pitch', yaw']`` and ``dw_W = E q'' + E' q'`` (``E'`` exact, not
differenced). So the heave at the deck contains the pitch and roll lever arms to all orders, not only the
linear ``-x_D pitch + y_D roll`` of a small-angle superposition.

Frames: W is the steadily travelling frame of the ship's mean position (it moves with the ship's forward
speed, so it is inertial), origin at the mean free surface below G, z up; S is the ship frame at G, x
forward, y to port, z up.

Encounter frequency: a ship at speed U meets a wave of frequency w travelling in direction beta (beta = 0
following seas, pi head seas; the RAO set's convention) at ``w_e = w - w^2 U cos(beta) / g`` (deep water).
The ship's response to that wave (amplitude and phase per unit wave amplitude) is the RAO set's at speed U
(``rao(w, beta)``, :meth:`helideck.sea.rao.RAOSet.interp` with ``speed_m_s``): the equations of motion
solved at the encounter frequency, with the wave's force at its own frequency and the forward-speed terms
of strip theory (:mod:`helideck.sea.forward_speed`, issue 16). The response evolves at ``w_e``.

Synthesis: the wave spectrum is discretised finely in wave frequency (and direction, for a spread sea);
every component is mapped to its encounter frequency and accumulated, as a complex amplitude with its own
random phase, into the nearest bin of the record's FFT grid (``dw_e = 2 pi / duration``). One inverse real
FFT per channel then gives the record, its derivatives (``i w_e``, ``-w_e^2``) exactly and consistently.
Following seas fold: components with ``w_e < 0`` appear at ``|w_e|`` with conjugated amplitude. The
expected variance of every channel is the sum of its components' ``|H a|^2 / 2`` whatever the heading or
speed (components sharing a bin add with independent phases); the frequencies are snapped to the grid by
at most ``dw_e / 2``, which is what makes the record periodic.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from helideck.errors import ParameterError, check_finite, check_positive
from helideck.kinematics.rotations import euler_rate_matrix, rpy_to_matrix
from helideck.sea.waves import encounter_frequency

__all__ = ["G_M_S2", "DeckMotionRecord", "HelideckLocation", "SeaStateSpec", "synthesize_ship_motion", "deck_motion",
           "sea_state_deck_motion",
           "encounter_frequency"]

G_M_S2 = 9.80665
#: A record shorter than this many peak periods is refused (below 100 :func:`~helideck.sea.waves.check_record`
#: warns): its spectral resolution cannot hold the peak.
MIN_PEAK_PERIODS = 10.0
DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class HelideckLocation:
    """Where the helideck sits on the ship.

    ``r_GD_S``: from the ship's CG to the helideck reference point (the centre of the robot's base), in S.
    Default: 28 m aft of the CG (a stern flight deck on a 74.4 m hull: the deck centre at ~ 0.38 L aft of
    midships, ASSUMED), on the centreline, 3.5 m above the CG (main deck ~ 2.6 m freeboard plus the CG
    below the waterline; ASSUMED). ``z_G_W``: height of the CG above the mean free surface.
    """

    r_GD_S: tuple[float, float, float] = (-28.0, 0.0, 3.5)
    z_G_W: float = 0.0

    def __post_init__(self) -> None:
        if len(self.r_GD_S) != 3:
            raise ParameterError("r_GD_S", self.r_GD_S, "three coordinates (x, y, z) [m]")
        for i, v in enumerate(self.r_GD_S):
            check_finite(f"r_GD_S[{i}]", v)
        check_finite("z_G_W", self.z_G_W)


@dataclass
class DeckMotionRecord:
    """A record of ship and deck motion, SI and radians, rows = samples.

    Attributes
    ----------
    t : (N,) [s]
    eta : (N,) wave elevation at G's mean position [m]
    ship : (N, 6) ship motion at G: surge, sway, heave [m], roll, pitch, yaw [rad]
    ship_dot, ship_ddot : (N, 6) their first and second time derivatives
    p_WD, v_WD, a_WD : (N, 3) position, velocity, acceleration of the helideck point in W [m, m/s, m/s^2]
    rpy_WS : (N, 3) deck attitude = ship attitude (roll, pitch, yaw) [rad]
    w_W, dw_W : (N, 3) angular velocity and acceleration in W [rad/s, rad/s^2]
    inputs : dict, what made the record (sea state, speed, heading, seed, lever arm, RAO provenance)
    """

    t: np.ndarray
    eta: np.ndarray
    ship: np.ndarray
    ship_dot: np.ndarray
    ship_ddot: np.ndarray
    p_WD: np.ndarray
    v_WD: np.ndarray
    a_WD: np.ndarray
    rpy_WS: np.ndarray
    w_W: np.ndarray
    dw_W: np.ndarray
    inputs: dict

    @property
    def base_pose_W(self) -> np.ndarray:
        """(N, 6) ``(x, y, z, roll, pitch, yaw)`` of the robot's base in W: what drives the plants."""
        return np.column_stack([self.p_WD, self.rpy_WS])


def synthesize_ship_motion(
    S: Callable[[np.ndarray], np.ndarray],
    rao: Callable[[np.ndarray, np.ndarray], np.ndarray],
    beta_mean: float,
    speed_m_s: float,
    duration_s: float,
    rate_hz: float,
    seed: int,
    *,
    omega_range: tuple[float, float] = (0.15, 3.0),
    n_omega: int | None = None,
    spreading: Callable[[np.ndarray], np.ndarray] | None = None,
    n_directions: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Records of the wave elevation and the six ship motions (and their derivatives) at G.

    Parameters
    ----------
    S : callable
        One-sided wave spectrum ``S(w)`` [m^2 s/rad].
    rao : callable
        ``rao(w, beta) -> (6, n)`` complex RAOs per unit wave amplitude (e^{+i w t}, phase at G).
    beta_mean : float
        Mean wave direction relative to the ship [rad] (0 following, pi head seas).
    speed_m_s : float
        Ship speed [m/s].
    duration_s, rate_hz : float
        Record length [s] and sample rate [Hz].
    seed : int
        Seed of the random phases (every record is reproducible).
    omega_range, n_omega : the fine wave-frequency discretisation (default: 4000 components, or two per
        FFT bin of the record if that is more).
    spreading : callable, optional
        ``D(theta - beta_mean)`` [1/rad]; with ``n_directions`` > 1 the sea is short-crested.

    Returns
    -------
    t : (N,) [s]
    x : (3, 7, N) for derivative order 0, 1, 2: channels eta, surge, sway, heave, roll, pitch, yaw
    energy : (7,) the expected variance of each channel, the sum of its components' |H a|^2 / 2
    """
    duration_s = check_positive("duration_s", duration_s)
    rate_hz = check_positive("rate_hz", rate_hz)
    check_positive("speed_m_s", speed_m_s, strict=False)
    check_finite("beta_mean", beta_mean)
    n = int(round(duration_s * rate_hz))
    if n < 16:
        raise ParameterError("duration_s", duration_s, f">= {16 / rate_hz:g} s (16 samples at {rate_hz:g} Hz)")
    w_lo, w_hi = omega_range
    if not (0.0 < w_lo < w_hi):
        raise ParameterError("omega_range", omega_range, "0 < omega_min < omega_max [rad/s]")
    dt = 1.0 / rate_hz
    T = n * dt
    dwe = 2.0 * math.pi / T
    nb = n // 2 + 1
    if n_omega is None:
        n_omega = max(4000, int(2 * (w_hi - w_lo) / dwe))
    # fine wave-frequency grid (midpoints) x directions
    edges = np.linspace(w_lo, w_hi, n_omega + 1)
    w = 0.5 * (edges[1:] + edges[:-1])
    dw = np.diff(edges)
    if n_directions > 1:
        if spreading is None:
            raise ParameterError("spreading", None, "a spreading function when n_directions > 1")
        th_edges = np.linspace(-math.pi, math.pi, n_directions + 1)
        th = 0.5 * (th_edges[1:] + th_edges[:-1])
        dth = np.diff(th_edges)
        D = np.asarray(spreading(th), float) * dth
        D = D / D.sum()  # the discrete weights sum to one: m0 is kept exactly
    else:
        th = np.zeros(1)
        D = np.ones(1)
    Sw = np.asarray(S(w), float)
    if Sw.shape != w.shape or not np.all(np.isfinite(Sw)) or np.any(Sw < 0):
        raise ParameterError("S", "spectrum values", "finite and >= 0 on the frequency grid")
    rng = np.random.default_rng(seed)
    C = np.zeros((7, nb), complex)
    energy = np.zeros(7)
    for j, (thj, Dj) in enumerate(zip(th, D)):
        if Dj <= 0.0:
            continue
        beta = beta_mean + thj
        amp = np.sqrt(2.0 * Sw * dw * Dj)
        phase = rng.uniform(0.0, 2.0 * math.pi, w.size)
        H = np.empty((7, w.size), complex)
        H[0] = 1.0
        H[1:] = rao(w, np.full(w.size, beta))
        we = encounter_frequency(w, speed_m_s, beta)
        z = H * (amp * np.exp(1j * phase))  # complex amplitude of each component, e^{+i w_e t}
        neg = we < 0.0
        z[:, neg] = np.conj(z[:, neg])  # cos(w_e t + p) with w_e < 0 is cos(|w_e| t - p)
        k = np.rint(np.abs(we) / dwe).astype(np.int64)
        keep = (k >= 1) & (k < nb - 1)  # the mean and the Nyquist bin carry nothing
        for c in range(7):
            np.add.at(C[c], k[keep], z[c, keep])
        energy += 0.5 * np.sum(np.abs(z[:, keep]) ** 2, axis=1)
    wk = np.arange(nb) * dwe
    t = np.arange(n) * dt
    x = np.empty((3, 7, n))
    # irfft of the one-sided complex amplitudes: x(t) = Re sum C_k e^{i w_k t} = irfft(C n / 2)
    for order, factor in enumerate((np.ones(nb), 1j * wk, -(wk ** 2))):
        x[order] = np.fft.irfft(C * factor * (n / 2.0), n=n, axis=1)
    return t, x, energy


def deck_motion(
    S: Callable[[np.ndarray], np.ndarray],
    rao: Callable[[np.ndarray, np.ndarray], np.ndarray],
    beta_mean: float,
    speed_m_s: float,
    duration_s: float,
    rate_hz: float,
    seed: int,
    location: HelideckLocation | None = None,
    **kw,
) -> DeckMotionRecord:
    """Deck motion record at the helideck (see the module docstring; arguments as
    :func:`synthesize_ship_motion`)."""
    loc = location or HelideckLocation()
    t, x, _ = synthesize_ship_motion(S, rao, beta_mean, speed_m_s, duration_s, rate_hz, seed, **kw)
    q, qd, qdd = x[0, 1:].T, x[1, 1:].T, x[2, 1:].T  # (N, 6)
    ang, angd, angdd = q[:, 3:], qd[:, 3:], qdd[:, 3:]
    R = rpy_to_matrix(ang[:, 0], ang[:, 1], ang[:, 2])  # (N, 3, 3)
    E = euler_rate_matrix(ang[:, 0], ang[:, 1])
    a, b = ang[:, 0], ang[:, 1]
    ad, bd = angd[:, 0], angd[:, 1]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    zero = np.zeros_like(a)
    # dE/dt = dE/da a' + dE/db b' (E's columns e_x, Rx(a) e_y, Rx(a) Ry(b) e_z; only columns 1, 2 vary)
    Ed = np.stack([
        np.stack([zero, zero, cb * bd], axis=-1),
        np.stack([zero, -sa * ad, -ca * cb * ad + sa * sb * bd], axis=-1),
        np.stack([zero, ca * ad, -sa * cb * ad - ca * sb * bd], axis=-1),
    ], axis=-2)
    w_W = np.einsum("nij,nj->ni", E, angd)
    dw_W = np.einsum("nij,nj->ni", E, angdd) + np.einsum("nij,nj->ni", Ed, angd)
    r = np.asarray(loc.r_GD_S, float)
    r_W = np.einsum("nij,j->ni", R, r)
    p_G = q[:, :3] + np.array([0.0, 0.0, loc.z_G_W])
    p_WD = p_G + r_W
    v_WD = qd[:, :3] + np.cross(w_W, r_W)
    a_WD = qdd[:, :3] + np.cross(dw_W, r_W) + np.cross(w_W, np.cross(w_W, r_W))
    inputs = {"beta_mean_rad": beta_mean, "speed_m_s": speed_m_s, "duration_s": duration_s, "rate_hz": rate_hz,
              "seed": seed, "r_GD_S_m": list(loc.r_GD_S), "z_G_W_m": loc.z_G_W}
    return DeckMotionRecord(t=t, eta=x[0, 0], ship=q, ship_dot=qd, ship_ddot=qdd, p_WD=p_WD, v_WD=v_WD, a_WD=a_WD,
                            rpy_WS=ang.copy(), w_W=w_W, dw_W=dw_W, inputs=inputs)


@dataclass(frozen=True)
class SeaStateSpec:
    """A short-term sea state: what :func:`sea_state_deck_motion` needs.

    Attributes
    ----------
    hs_m : significant wave height ``H_s`` [m], > 0
    tp_s, tz_s : exactly one of the peak period ``T_p`` or the mean zero-crossing period ``T_z`` [s]
    gamma : JONSWAP peak enhancement (1 = Pierson-Moskowitz; with ``tz_s`` only 1 is allowed, the thesis's
        PM in T_z)
    spectrum : ``"jonswap"`` or ``"pm"``
    spreading_s : cos-2s spreading exponent; 0 = long-crested (a single direction)
    n_directions : directions of a short-crested sea (used when ``spreading_s > 0``)
    """

    hs_m: float
    tp_s: float | None = None
    tz_s: float | None = None
    gamma: float = 3.3
    spectrum: str = "jonswap"
    spreading_s: float = 0.0
    n_directions: int = 24

    def __post_init__(self) -> None:
        check_positive("hs_m", self.hs_m)
        if (self.tp_s is None) == (self.tz_s is None):
            raise ParameterError("tp_s/tz_s", (self.tp_s, self.tz_s), "exactly one of tp_s or tz_s")
        if self.spectrum not in ("jonswap", "pm"):
            raise ParameterError("spectrum", self.spectrum, "'jonswap' or 'pm'")
        if self.tz_s is not None and self.spectrum == "jonswap" and self.gamma != 1.0:
            raise ParameterError("tz_s", self.tz_s, "used with spectrum 'pm' (JONSWAP takes tp_s)")
        check_positive("spreading_s", self.spreading_s, strict=False)
        if int(self.n_directions) < 1:
            raise ParameterError("n_directions", self.n_directions, ">= 1")

    def spectrum_fn(self) -> Callable[[np.ndarray], np.ndarray]:
        """``S(w)`` [m^2 s/rad] (validates the parameters once, here)."""
        from helideck.sea.spectra import jonswap, pierson_moskowitz

        import warnings

        from helideck.sea.spectra import SeaStateWarning

        if self.spectrum == "pm" or self.gamma == 1.0:
            tz, tp = self.tz_s, self.tp_s
            pierson_moskowitz(1.0, self.hs_m, tz=tz, tp=tp)  # raises or warns once, here
            return lambda w: pierson_moskowitz(w, self.hs_m, tz=tz, tp=tp)
        jonswap(1.0, self.hs_m, self.tp_s, self.gamma)  # raises or warns once, here

        def S(w: np.ndarray) -> np.ndarray:
            with warnings.catch_warnings():  # already said once above
                warnings.simplefilter("ignore", SeaStateWarning)
                return jonswap(w, self.hs_m, self.tp_s, self.gamma)

        return S

    def to_dict(self) -> dict:
        return {"hs_m": self.hs_m, "tp_s": self.tp_s, "tz_s": self.tz_s, "gamma": self.gamma,
                "spectrum": self.spectrum, "spreading_s": self.spreading_s, "n_directions": self.n_directions}


def sea_state_deck_motion(
    sea: SeaStateSpec,
    beta_rad: float,
    speed_m_s: float,
    duration_s: float,
    rate_hz: float,
    seed: int,
    *,
    rao=None,
    location: HelideckLocation | None = None,
    omega_range: tuple[float, float] = (0.15, 3.0),
    roll_damping=None,
) -> DeckMotionRecord:
    """Deck motion at the helideck for a sea state, the ship's RAOs and its speed and heading.

    Parameters
    ----------
    sea : SeaStateSpec
    beta_rad : mean wave direction of propagation relative to the ship [rad] (0 following, pi head seas,
        pi/2 waves travelling to port)
    speed_m_s : ship speed [m/s], >= 0
    duration_s, rate_hz, seed : the record; the same seed gives the same record
    rao : :class:`~helideck.sea.rao.RAOSet`, default the shipped Sierra-class set
        (:func:`~helideck.sea.rao.load_shipped`)
    location : the helideck lever arm (default :class:`HelideckLocation`)
    roll_damping : :class:`~helideck.sea.roll_damping.RollDampingModel`, optional
        The roll damping from Ikeda's components, linearised for this sea state, heading and speed
        (:func:`~helideck.sea.roll_damping.equivalent_roll_damping`), in place of the set's constant
        fraction of critical; the converged result is in ``inputs["roll_damping"]``.
    """
    from helideck.sea.rao import load_shipped
    from helideck.sea.spectra import cos2s_spreading

    from helideck.sea.spectra import PM_TP_OVER_TZ
    from helideck.sea.waves import check_record

    S = sea.spectrum_fn()
    tp = sea.tp_s if sea.tp_s is not None else PM_TP_OVER_TZ * sea.tz_s
    rc = check_record(2.0 * math.pi / tp, duration_s, rate_hz, spectrum=S)  # warns on marginal records
    if rc.peak_periods < MIN_PEAK_PERIODS:
        raise ParameterError("duration_s", duration_s, f">= {MIN_PEAK_PERIODS * tp:.4g} s "
                             f"({MIN_PEAK_PERIODS:g} peak periods of T_p = {tp:.4g} s)",
                             "a shorter record does not represent the spectrum")
    raos = load_shipped() if rao is None else rao
    U = raos.check_speed(speed_m_s)  # refused before anything is synthesised
    raos.check_heading(beta_rad)
    kw = {}
    if sea.spreading_s > 0.0:
        kw = {"spreading": lambda th: cos2s_spreading(th, 0.0, sea.spreading_s),
              "n_directions": int(sea.n_directions)}
    roll = None
    if roll_damping is not None:
        from helideck.sea.roll_damping import equivalent_roll_damping

        wgrid = np.linspace(max(omega_range[0], raos.omega[0]), min(omega_range[1], raos.omega[-1]), 800)
        roll = equivalent_roll_damping(raos, roll_damping, wgrid, S(wgrid), beta_rad, U)

    def rao_at_speed(w, b):
        return raos.interp(w, b, speed_m_s=U, roll_extra=None if roll is None else roll.extra_b44)

    rec = deck_motion(S, rao_at_speed, beta_rad, speed_m_s, duration_s, rate_hz, seed, location,
                      omega_range=omega_range, **kw)
    from helideck.sea.forward_speed import COURSE_KEEPING_PERIOD_S

    rec.inputs.update({"sea_state": sea.to_dict(),
                       "rao": {k: raos.attrs.get(k) for k in ("vessel", "bem_solver", "mesh_panels_hull",
                                                              "roll_damping_ratio", "source", "created")
                               if raos.attrs.get(k) is not None},
                       "roll_damping": ({"model": "constant", "roll_damping_ratio": raos.attrs.get("roll_damping_ratio")}
                                        if roll is None else {"model": "ikeda", **roll_damping.to_dict(), **roll.to_dict()}),
                       "ship_response": ("zero-speed RAO table" if U == 0.0 and roll is None else
                                         "encounter-frequency equations of motion with Salvesen-Tuck-Faltinsen "
                                         f"speed terms, course keeping {COURSE_KEEPING_PERIOD_S:g} s "
                                         "(helideck.sea.forward_speed)")})
    return rec
