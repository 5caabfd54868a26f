"""Algebraic identification of the mass each actuator carries (thesis 4.49-4.57).

Plant of one actuator (SI units)::

    m (x'' + g) + b x' = F                                                   (P)

``x`` the actuator position along its axis [m], ``F`` its force [N] (> 0
pushes), ``g`` the known gravity component along the axis [m/s^2] (0 with
gravity off, as in the SOMIM runs), ``b`` viscous damping [N s/m] (known, or
estimated jointly), ``m`` the unknown mass [kg]. The initial position and
velocity are unknown.

Derivation (``docs/identification.md``): Laplace-transform (P) on a window
starting at ``t0``, differentiate twice in ``s`` (this annihilates every term
in ``x(t0)`` and ``x'(t0)``) and multiply by ``s^-n`` (``n = 2`` as in the
thesis, ``n = 3`` by default: no raw sample of ``x`` is left, only integrals).
With ``tau = t - t0`` and the moments ``M_k[f](tau) = int_0^tau sigma^k f``::

    m D_n(tau) + b Q_n(tau) = P_n(tau)                                       (E)

    n = 2:  D = tau^2 x + 2 tau M0[x] - 6 M1[x] + g tau^4 / 12
            Q = 3 M2[x] - 2 tau M1[x]
            P = tau M2[F] - M3[F]
    n = 3:  D = tau^2 M0[x] - 6 tau M1[x] + 6 M2[x] + g tau^5 / 60
            Q = 3 tau M2[x] - 2 M3[x] - tau^2 M1[x]
            P = (tau^2 M2[F] - 2 tau M3[F] + M4[F]) / 2

``mode="ratio"`` is the thesis's estimator ``m = (P - b Q) / D`` at every
sample; ``mode="lsq"`` (default) solves (E) in the least-squares sense over
the window, ``m = int D (P - b Q) / int D^2``, whose denominator never crosses
zero; with ``estimate_damping`` the 2x2 normal equations give ``m`` and ``b``.

Restart policy: two integrator banks, staggered by half a window, each
restarted when it is ``window_s`` old (postponed while the other bank has no
valid estimate, up to ``max_window_s``); the output is the older valid bank
(once a first estimate exists, never one younger than ``change_age_s``). When
the younger bank (at least ``change_age_s`` old and excited by at least
``change_min_excitation_m``) and the older one disagree by more than
``change_tol`` for ``change_hold_s``, a mass change is declared: the older bank
restarts at once (status ``RESTARTED``) and the output hands over to it as soon
as it is ``change_age_s`` old; the bank that straddled the change then waits
half a window before it starts again, which restores the stagger.

The kernel :func:`ident_step` works on a parameter array ``p``
(:meth:`IdentifierParams.pack`) and a state array ``s`` (layout below) and is
allocation-free, so a numba closed-loop engine can call it at 1 kHz.

Parameter array ``p`` (``P_SIZE`` floats)
=========================================

====  ========================  ====================================================
slot  name                      content
====  ========================  ====================================================
0     ``P_GRAVITY``             ``g`` along the actuator axis [m/s^2]
1     ``P_DAMPING``             ``b`` [N s/m] (known value; reported while estimating)
2     ``P_EPSILON``             ``epsilon``: a bank is not used before this age [s]
3     ``P_WINDOW``              ``window_s``: periodic restart age [s] (inf: never)
4     ``P_CHANGE_TOL``          relative disagreement that declares a mass change (0: off)
5     ``P_CHANGE_AGE``          least age of the younger bank for the change test [s]
6     ``P_CHANGE_HOLD``         time the disagreement must persist [s]
7     ``P_MIN_EXCITATION``      least excitation (equivalent displacement) [m]
8     ``P_MASS_GUESS``          value returned until a first valid estimate [kg]
9     ``P_ORDER``               ``n`` of ``s^-n``: 2 (thesis) or 3
10    ``P_MODE``                0 ratio (thesis), 1 least squares
11    ``P_EST_DAMPING``         1: estimate ``b`` jointly (least squares only)
12    ``P_MIN_INDEPENDENCE``    least ``1 - rho^2`` of the (D, Q) regressors (joint)
13    ``P_MAX_AGE``             hard limit on a bank's age [s]
14    ``P_FORCE_ZOH``           1: ``F`` is held from each sample to the next (digital controller)
15    ``P_CHANGE_EXC``          least excitation of the younger bank for the change test [m]
====  ========================  ====================================================

State array ``s`` (``STATE_SIZE`` floats): header then two banks
================================================================

====  ==================  =====================================================
slot  name                content
====  ==================  =====================================================
0     ``S_T_LAST``        time of the last accepted sample [s] (NaN: none)
1     ``S_T_EPOCH``       reset time ``t0`` [s]; earlier samples are ignored
2     ``S_MASS``          current output ``m`` [kg] (guess, then held/valid)
3     ``S_DAMPING``       current ``b`` [N s/m]
4     ``S_STATUS``        :class:`IdentStatus` code of the last step
5     ``S_OUT_BANK``      bank giving the output (0, 1; -1 none)
6     ``S_PENDING``       bank restarted by a change, awaiting hand-over (-1 none)
7     ``S_PERSIST``       time the change test has fired continuously [s]
8     ``S_T_CHANGE``      time of the last change-triggered restart [s] (NaN)
9     ``S_N_CHANGE``      number of change-triggered restarts
10    ``S_N_PERIODIC``    number of periodic restarts
11    ``S_EVER_VALID``    1 once a valid estimate has been produced
12    ``S_N_SAMPLES``     samples accepted since reset
16+   bank 0 (``BANK`` slots), then bank 1 at ``16 + BANK``
====  ==================  =====================================================

Bank (offset ``o = HDR + k * BANK``):

====== ============ ========================================================
slots  name         content
====== ============ ========================================================
0      ``B_ACTIVE`` 1 integrating, 0 idle
1      ``B_T0``     idle: scheduled start (NaN: unscheduled); active: ``t0`` [s]
2      ``B_N``      samples in the window
3      ``B_X_REF``  position at ``t0`` [m], subtracted (D, Q are offset-free)
4-9    ``B_SIG``    last ``NH = 6`` values of ``tau = t - t0`` [s] (newest last)
10-15  ``B_X``      last six ``x - x_ref`` [m]
16-21  ``B_F``      last six ``F`` [N]
22-25  ``B_MX``     ``M0..M3[x]``
26-28  ``B_MF``     ``M2..M4[F]``
29-31  ``B_PREV``   ``D, Q, P`` at the previous sample
32-36  ``B_S``      ``int D^2, int D Q, int Q^2, int D P, int Q P``
37     ``B_MASS``   bank estimate of ``m`` [kg] (NaN: none)
38     ``B_DAMP``   bank estimate of ``b`` [N s/m]
39     ``B_EXC``    excitation [m]
40     ``B_VALID``  1 if the estimate passes every test
41     ``B_INDEP``  ``1 - rho^2`` of (D, Q) (joint estimation)
42     ``B_TRUSTED`` 1 once this window has given the output
====== ============ ========================================================

``BANK = 43``, ``STATE_SIZE = 16 + 2 * 43 = 102``.

The moments are integrated exactly over the quintic through the last six
samples of ``x`` and ``F`` (5-point Gauss-Legendre; sixth order, any sample
spacing, exact for quintic signals); while a window holds six samples or
fewer it is re-integrated with the interpolant through all of them. A bank is
not used before it holds six samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from helideck.errors import ParameterError, check_finite

__all__ = [
    "IdentStatus",
    "IdentifierParams",
    "AlgebraicIdentifier",
    "IdentificationTrace",
    "identify_offline",
    "ident_step",
    "ident_reset",
    "P_SIZE",
    "STATE_SIZE",
    "S_MASS",
    "S_DAMPING",
    "S_STATUS",
]

# ------------------------------------------------------------------ layout
P_GRAVITY = 0
P_DAMPING = 1
P_EPSILON = 2
P_WINDOW = 3
P_CHANGE_TOL = 4
P_CHANGE_AGE = 5
P_CHANGE_HOLD = 6
P_MIN_EXCITATION = 7
P_MASS_GUESS = 8
P_ORDER = 9
P_MODE = 10
P_EST_DAMPING = 11
P_MIN_INDEPENDENCE = 12
P_MAX_AGE = 13
P_FORCE_ZOH = 14
P_CHANGE_EXC = 15
P_SIZE = 16

S_T_LAST = 0
S_T_EPOCH = 1
S_MASS = 2
S_DAMPING = 3
S_STATUS = 4
S_OUT_BANK = 5
S_PENDING = 6
S_PERSIST = 7
S_T_CHANGE = 8
S_N_CHANGE = 9
S_N_PERIODIC = 10
S_EVER_VALID = 11
S_N_SAMPLES = 12
HDR = 16

B_ACTIVE = 0
B_T0 = 1
B_N = 2
B_X_REF = 3
NH = 6  # samples kept per bank: quintic interpolation
B_SIG = 4
B_X = B_SIG + NH
B_F = B_X + NH
B_MX = B_F + NH
B_MF = B_MX + 4
B_PREV = B_MF + 3
B_S = B_PREV + 3
B_MASS = B_S + 5
B_DAMP = B_MASS + 1
B_EXC = B_MASS + 2
B_VALID = B_MASS + 3
B_INDEP = B_MASS + 4
B_TRUSTED = B_MASS + 5
BANK = B_MASS + 6
STATE_SIZE = HDR + 2 * BANK

# status codes (mirrored by IdentStatus)
WARMING_UP = 0
VALID = 1
RESTARTED = 2
ILL_CONDITIONED = 3
BAD_INPUT = 4

MODE_RATIO = 0
MODE_LSQ = 1

# 5-point Gauss-Legendre on [-1, 1] (exact to degree 9)
_GL_X1 = 0.5384693101056830910
_GL_X2 = 0.9061798459386639928
_GL_W0 = 0.5688888888888888889
_GL_W1 = 0.4786286704993664680
_GL_W2 = 0.2369268850561890875


class IdentStatus(IntEnum):
    """Outcome of one identifier step."""

    WARMING_UP = WARMING_UP  #: ``t < t0 + epsilon``: the guess (or held value) is returned
    VALID = VALID  #: a bank passed every test; its estimate is returned
    RESTARTED = RESTARTED  #: a mass change was detected at this sample and a bank restarted
    ILL_CONDITIONED = ILL_CONDITIONED  #: too little excitation: the last valid value is held
    BAD_INPUT = BAD_INPUT  #: non-finite input or non-increasing time (kernel only; the class raises)


# ------------------------------------------------------------------ kernels
@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _lagrange(s, o, first, j, g):
    """Lagrange basis ``L_j(g)`` over the history nodes ``first..NH-1`` of bank ``o``."""
    sj = s[o + B_SIG + j]
    r = 1.0
    for i in range(first, NH):
        if i != j:
            si = s[o + B_SIG + i]
            r *= (g - si) / (sj - si)
    return r


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _add_interval(s, o, first, k, zoh):
    """Add ``int_{tau_k}^{tau_k+1} sigma^j f`` to the moments, ``f`` the interpolant of ``x`` and ``F``
    through the history nodes ``first..NH-1``.

    Five-point Gauss-Legendre is exact for ``sigma^4`` times a quintic (degree 9),
    so every moment of a quintic signal is integrated exactly. With ``zoh`` the
    force is the value held from node ``k`` (exact for a zero-order hold).
    """
    a = s[o + B_SIG + k]
    b = s[o + B_SIG + k + 1]
    hh = 0.5 * (b - a)
    c = 0.5 * (a + b)
    for q in range(5):
        if q == 0:
            g = c
            w = _GL_W0 * hh
        elif q == 1:
            g = c - _GL_X1 * hh
            w = _GL_W1 * hh
        elif q == 2:
            g = c + _GL_X1 * hh
            w = _GL_W1 * hh
        elif q == 3:
            g = c - _GL_X2 * hh
            w = _GL_W2 * hh
        else:
            g = c + _GL_X2 * hh
            w = _GL_W2 * hh
        xv = 0.0
        fv = s[o + B_F + k] if zoh else 0.0
        for j in range(first, NH):
            lj = _lagrange(s, o, first, j, g)
            xv += lj * s[o + B_X + j]
            if not zoh:
                fv += lj * s[o + B_F + j]
        wx = w * xv
        wf = w * fv
        s[o + B_MX + 0] += wx
        wx *= g
        s[o + B_MX + 1] += wx
        wx *= g
        wf *= g * g
        s[o + B_MX + 2] += wx
        s[o + B_MF + 0] += wf
        wx *= g
        wf *= g
        s[o + B_MX + 3] += wx
        s[o + B_MF + 1] += wf
        wf *= g
        s[o + B_MF + 2] += wf


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _bank_start(s, o, t, x, u):
    """(Re)start bank ``o`` with the sample ``(t, x, u)`` as its first node."""
    s[o + B_ACTIVE] = 1.0
    s[o + B_T0] = t
    s[o + B_N] = 1.0
    s[o + B_X_REF] = x
    for i in range(NH):
        s[o + B_SIG + i] = 0.0
        s[o + B_X + i] = 0.0
        s[o + B_F + i] = u
    for i in range(B_MX, BANK):
        s[o + i] = 0.0
    s[o + B_MASS] = math.nan
    s[o + B_DAMP] = math.nan


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _bank_idle(s, o, t_start):
    s[o + B_ACTIVE] = 0.0
    s[o + B_T0] = t_start
    s[o + B_N] = 0.0
    s[o + B_VALID] = 0.0
    s[o + B_TRUSTED] = 0.0
    s[o + B_MASS] = math.nan
    s[o + B_DAMP] = math.nan


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _bank_push(s, o, t, x, u, zoh):
    """Append a sample to bank ``o`` and integrate the moments to it."""
    for i in range(NH - 1):
        s[o + B_SIG + i] = s[o + B_SIG + i + 1]
        s[o + B_X + i] = s[o + B_X + i + 1]
        s[o + B_F + i] = s[o + B_F + i + 1]
    s[o + B_SIG + NH - 1] = t - s[o + B_T0]
    s[o + B_X + NH - 1] = x - s[o + B_X_REF]
    s[o + B_F + NH - 1] = u
    n = int(s[o + B_N]) + 1
    s[o + B_N] = n
    if n <= NH:
        # re-integrate from t0 with the interpolant through every sample so far
        first = NH - n
        for i in range(4):
            s[o + B_MX + i] = 0.0
        for i in range(3):
            s[o + B_MF + i] = 0.0
        for k in range(first, NH - 1):
            _add_interval(s, o, first, k, zoh)
    else:
        _add_interval(s, o, 0, NH - 2, zoh)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _bank_eval(p, s, o):
    """Regressors of (E) at the newest sample, least-squares sums and the bank estimate."""
    n = int(s[o + B_N])
    tau = s[o + B_SIG + NH - 1]
    g = p[P_GRAVITY]
    m0 = s[o + B_MX + 0]
    m1 = s[o + B_MX + 1]
    m2 = s[o + B_MX + 2]
    m3 = s[o + B_MX + 3]
    f2 = s[o + B_MF + 0]
    f3 = s[o + B_MF + 1]
    f4 = s[o + B_MF + 2]
    t2 = tau * tau
    if p[P_ORDER] < 2.5:
        D = t2 * s[o + B_X + NH - 1] + 2.0 * tau * m0 - 6.0 * m1 + g * t2 * t2 / 12.0
        Q = 3.0 * m2 - 2.0 * tau * m1
        P = tau * f2 - f3
        cn = 1.0
        tn = t2
    else:
        D = t2 * m0 - 6.0 * tau * m1 + 6.0 * m2 + g * t2 * t2 * tau / 60.0
        Q = 3.0 * tau * m2 - 2.0 * m3 - t2 * m1
        P = 0.5 * (t2 * f2 - 2.0 * tau * f3 + f4)
        cn = 5.0
        tn = t2 * tau
    if n >= 2:
        h = tau - s[o + B_SIG + NH - 2]
        Dp = s[o + B_PREV + 0]
        Qp = s[o + B_PREV + 1]
        Pp = s[o + B_PREV + 2]
        hh = 0.5 * h
        s[o + B_S + 0] += hh * (Dp * Dp + D * D)
        s[o + B_S + 1] += hh * (Dp * Qp + D * Q)
        s[o + B_S + 2] += hh * (Qp * Qp + Q * Q)
        s[o + B_S + 3] += hh * (Dp * Pp + D * P)
        s[o + B_S + 4] += hh * (Qp * Pp + Q * P)
    s[o + B_PREV + 0] = D
    s[o + B_PREV + 1] = Q
    s[o + B_PREV + 2] = P

    b = p[P_DAMPING]
    valid = n >= NH and tau >= p[P_EPSILON]
    m = math.nan
    indep = 1.0
    if p[P_MODE] < 0.5:  # ratio (thesis 4.56, corrected)
        exc = cn * abs(D) / tn if tau > 0.0 else 0.0
        if D != 0.0:
            m = (P - b * Q) / D
    else:  # least squares over the window
        sdd = s[o + B_S + 0]
        sdq = s[o + B_S + 1]
        sqq = s[o + B_S + 2]
        rd = s[o + B_S + 3]
        rq = s[o + B_S + 4]
        exc = cn * math.sqrt(sdd / tau) / tn if tau > 0.0 else 0.0
        if p[P_EST_DAMPING] > 0.5:
            det = sdd * sqq - sdq * sdq
            den = sdd * sqq
            indep = det / den if den > 0.0 else 0.0
            if det > 0.0:
                m = (rd * sqq - rq * sdq) / det
                b = (sdd * rq - sdq * rd) / det
            if not (indep >= p[P_MIN_INDEPENDENCE]):
                valid = False
        elif sdd > 0.0:
            m = (rd - b * sdq) / sdd
    if not (exc >= p[P_MIN_EXCITATION]):
        valid = False
    if not (math.isfinite(m) and m > 0.0 and math.isfinite(b)):
        valid = False
    s[o + B_MASS] = m
    s[o + B_DAMP] = b
    s[o + B_EXC] = exc
    s[o + B_INDEP] = indep
    s[o + B_VALID] = 1.0 if valid else 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def ident_reset(p, s, t0):
    """Re-initialise the state ``s`` (``STATE_SIZE`` floats) at time ``t0`` [s].

    Samples before ``t0`` are ignored; ``t0 = -inf`` starts at the next sample.
    """
    for i in range(s.shape[0]):
        s[i] = 0.0
    s[S_T_LAST] = math.nan
    s[S_T_EPOCH] = t0
    s[S_MASS] = p[P_MASS_GUESS]
    s[S_DAMPING] = p[P_DAMPING]
    s[S_STATUS] = WARMING_UP
    s[S_OUT_BANK] = -1.0
    s[S_PENDING] = -1.0
    s[S_T_CHANGE] = math.nan
    _bank_idle(s, HDR, t0)
    _bank_idle(s, HDR + BANK, math.nan)


@njit(cache=True, nogil=True, error_model="numpy")
def ident_step(p, s, t, x, u):
    """One identifier step; returns the current mass estimate [kg].

    Parameters
    ----------
    p : ndarray (P_SIZE,)
        Packed parameters (:meth:`IdentifierParams.pack`).
    s : ndarray (STATE_SIZE,)
        State, updated in place (initialise with :func:`ident_reset`).
    t : float
        Sample time [s], strictly increasing.
    x : float
        Measured actuator position [m].
    u : float
        Applied actuator force [N].

    Returns
    -------
    float
        The mass estimate [kg]: the guess until the first valid estimate, then
        the output bank's estimate, or the last valid one while no bank is
        valid. The status code is left in ``s[S_STATUS]``; on bad input
        (non-finite value, ``t`` not after the previous sample) it is
        ``BAD_INPUT`` and nothing else changes.
    """
    t_last = s[S_T_LAST]
    if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(u)) or t <= t_last:
        s[S_STATUS] = BAD_INPUT
        return s[S_MASS]
    dt = t - t_last if t_last == t_last else 0.0
    s[S_T_LAST] = t
    if t < s[S_T_EPOCH]:
        s[S_STATUS] = ILL_CONDITIONED if s[S_EVER_VALID] > 0.5 else WARMING_UP
        return s[S_MASS]
    s[S_N_SAMPLES] += 1.0
    win = p[P_WINDOW]
    o0 = HDR
    o1 = HDR + BANK

    # 1. starts, periodic restarts, integration
    for k in range(2):
        o = o0 if k == 0 else o1
        other = o1 if k == 0 else o0
        if s[o + B_ACTIVE] < 0.5:
            ts = s[o + B_T0]
            if ts == ts and t >= ts:
                _bank_start(s, o, t, x, u)
                if k == 0 and s[o1 + B_ACTIVE] < 0.5 and not (s[o1 + B_T0] == s[o1 + B_T0]):
                    s[o1 + B_T0] = t + 0.5 * win
        else:
            age = t - s[o + B_T0]
            other_ok = s[other + B_ACTIVE] > 0.5 and s[other + B_VALID] > 0.5
            if age >= win and (other_ok or age >= p[P_MAX_AGE]):
                _bank_start(s, o, t, x, u)
                s[S_N_PERIODIC] += 1.0
                if s[S_PENDING] == k:
                    s[S_PENDING] = -1.0
            else:
                _bank_push(s, o, t, x, u, p[P_FORCE_ZOH] > 0.5)
    for k in range(2):
        o = o0 if k == 0 else o1
        if s[o + B_ACTIVE] > 0.5:
            _bank_eval(p, s, o)

    status = VALID
    v0 = s[o0 + B_ACTIVE] > 0.5 and s[o0 + B_VALID] > 0.5
    v1 = s[o1 + B_ACTIVE] > 0.5 and s[o1 + B_VALID] > 0.5
    age0 = t - s[o0 + B_T0] if s[o0 + B_ACTIVE] > 0.5 else -1.0
    age1 = t - s[o1 + B_T0] if s[o1 + B_ACTIVE] > 0.5 else -1.0

    # 2. hand-over to the bank restarted by a detected change
    pend = int(s[S_PENDING])
    if pend >= 0:
        of = o0 if pend == 0 else o1
        os_ = o1 if pend == 0 else o0
        vf = v0 if pend == 0 else v1
        agef = age0 if pend == 0 else age1
        if vf and agef >= p[P_CHANGE_AGE]:
            _bank_idle(s, os_, s[of + B_T0] + 0.5 * win)
            s[S_PENDING] = -1.0
            s[S_PERSIST] = 0.0
            if pend == 0:
                v1 = False
                age1 = -1.0
            else:
                v0 = False
                age0 = -1.0
            s[S_OUT_BANK] = pend
            pend = -1

    # 3. change detection: the younger bank disagrees with the older one
    if pend < 0 and p[P_CHANGE_TOL] > 0.0 and v0 and v1:
        if age0 >= age1:
            oo = o0
            oy = o1
            ko = 0
            agey = age1
        else:
            oo = o1
            oy = o0
            ko = 1
            agey = age0
        mo = s[oo + B_MASS]
        my = s[oy + B_MASS]
        if agey >= p[P_CHANGE_AGE] and s[oy + B_EXC] >= p[P_CHANGE_EXC] \
                and abs(my - mo) > p[P_CHANGE_TOL] * abs(mo):
            s[S_PERSIST] += dt
            if s[S_PERSIST] >= p[P_CHANGE_HOLD]:
                _bank_start(s, oo, t, x, u)
                _bank_eval(p, s, oo)
                s[S_PENDING] = ko
                s[S_PERSIST] = 0.0
                s[S_N_CHANGE] += 1.0
                s[S_T_CHANGE] = t
                status = RESTARTED
                pend = ko
                if ko == 0:
                    v0 = False
                    age0 = 0.0
                else:
                    v1 = False
                    age1 = 0.0
        else:
            s[S_PERSIST] = 0.0
    elif pend < 0:
        s[S_PERSIST] = 0.0

    # 4. output: the suspect bank while a hand-over is pending, else the older valid bank
    # (once identified, a bank younger than change_age_s is not trusted with the output)
    if s[S_EVER_VALID] > 0.5:
        e0 = v0 and (age0 >= p[P_CHANGE_AGE] or s[o0 + B_TRUSTED] > 0.5)
        e1 = v1 and (age1 >= p[P_CHANGE_AGE] or s[o1 + B_TRUSTED] > 0.5)
    else:
        e0 = v0
        e1 = v1
    out = -1
    if pend >= 0:
        if pend == 0 and e1:
            out = 1
        elif pend == 1 and e0:
            out = 0
    else:
        if e0 and e1:
            out = 0 if age0 >= age1 else 1
        elif e0:
            out = 0
        elif e1:
            out = 1
    if out >= 0:
        oo = o0 if out == 0 else o1
        s[S_MASS] = s[oo + B_MASS]
        s[S_DAMPING] = s[oo + B_DAMP]
        s[S_OUT_BANK] = out
        s[oo + B_TRUSTED] = 1.0
        s[S_EVER_VALID] = 1.0
    else:
        s[S_OUT_BANK] = -1.0
        if status != RESTARTED:
            status = ILL_CONDITIONED if max(age0, age1) >= p[P_EPSILON] else WARMING_UP
    s[S_STATUS] = status
    return s[S_MASS]


@njit(cache=True, nogil=True, error_model="numpy")
def _run(p, s, t, x, u, mass, damping, status):
    for k in range(t.shape[0]):
        mass[k] = ident_step(p, s, t[k], x[k], u[k])
        damping[k] = s[S_DAMPING]
        status[k] = int(s[S_STATUS])


# ------------------------------------------------------------------ Python API
def _check_nonneg(name: str, value: float) -> float:
    v = check_finite(name, value)
    if v < 0.0:
        raise ParameterError(name, v, ">= 0")
    return v


@dataclass(frozen=True)
class IdentifierParams:
    """Settings of the algebraic mass identifier (validated).

    Parameters
    ----------
    gravity_m_s2 : float
        Known gravity component along the actuator axis [m/s^2]; 0 with
        gravity off. Any sign (the axis may point down).
    damping_N_s_m : float
        Viscous damping ``b`` [N s/m], >= 0. Known value, or the value
        reported before the first joint estimate when ``estimate_damping``.
    mass_guess_kg : float
        Value returned until the first valid estimate [kg], > 0.
    epsilon_s : float
        ``epsilon`` of (4.51): no bank is used before this age [s], > 0.
    window_s : float
        Periodic restart age of each bank [s], > 2 ``epsilon_s``; ``inf``
        disables restarts (one bank, never re-identifies).
    change_tol : float
        Relative disagreement between the two banks that declares a mass
        change, >= 0 (0 disables the test).
    change_age_s : float
        Least age of the younger bank for the change test, and of any bank
        before it may give the output once a first estimate exists [s];
        ``epsilon_s <= change_age_s < window_s / 2``.
    change_hold_s : float
        Time the disagreement must persist [s], >= 0.
    min_excitation_m : float
        Least excitation, as an equivalent displacement [m], > 0: ``c |D| /
        tau^n`` (ratio) or ``c sqrt(int D^2 / tau) / tau^n`` (least squares),
        ``c = (n + 2)! / 24``; for a constant acceleration ``a`` it equals
        ``(a + g) tau^2 / 12``. Set it several times the position noise.
    order : int
        ``n`` of the ``s^-n`` division: 2 (thesis, keeps a raw ``x`` sample)
        or 3 (default: integrals only, ~5x less noise).
    mode : str
        ``"lsq"`` (default) or ``"ratio"`` (the thesis's ``N/D``).
    estimate_damping : bool
        Estimate ``b`` with ``m`` (least squares only).
    min_independence : float
        Least ``1 - rho^2`` between the regressors ``D`` and ``Q`` for a joint
        estimate, in (0, 1).
    max_window_s : float or None
        A bank is restarted at this age even if the other bank is not valid
        [s]; default ``8 window_s``.
    force_zoh : bool
        The force is held constant from each sample to the next (a digital
        controller's zero-order hold, ``u`` of step k applied on ``[t_k, t_k+1)``);
        its integrals are then exact sums. Default: ``F`` is a smooth signal,
        interpolated like ``x``.
    change_min_excitation_m : float or None
        Least excitation of the younger bank for the change test [m]; default
        ``20 min_excitation_m``. A poorly excited young window is noisy and
        would raise false alarms.
    """

    gravity_m_s2: float = 0.0
    damping_N_s_m: float = 0.0
    mass_guess_kg: float = 1.0
    epsilon_s: float = 0.02
    window_s: float = 1.0
    change_tol: float = 0.05
    change_age_s: float = 0.15
    change_hold_s: float = 0.01
    min_excitation_m: float = 1e-5
    order: int = 3
    mode: str = "lsq"
    estimate_damping: bool = False
    min_independence: float = 1e-3
    max_window_s: float | None = None
    force_zoh: bool = False
    change_min_excitation_m: float | None = None

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(self, "gravity_m_s2", check_finite("gravity_m_s2", self.gravity_m_s2))
        _set(self, "damping_N_s_m", _check_nonneg("damping_N_s_m", self.damping_N_s_m))
        m = check_finite("mass_guess_kg", self.mass_guess_kg)
        if m <= 0.0:
            raise ParameterError("mass_guess_kg", m, "> 0 kg")
        _set(self, "mass_guess_kg", m)
        eps = check_finite("epsilon_s", self.epsilon_s)
        if eps <= 0.0:
            raise ParameterError("epsilon_s", eps, "> 0 s")
        _set(self, "epsilon_s", eps)
        w = float(self.window_s)
        if math.isnan(w) or w <= 2.0 * eps:
            raise ParameterError("window_s", w, f"> 2 epsilon_s = {2 * eps:.6g} s (or inf)")
        _set(self, "window_s", w)
        _set(self, "change_tol", _check_nonneg("change_tol", self.change_tol))
        ca = check_finite("change_age_s", self.change_age_s)
        if ca < eps or (math.isfinite(w) and ca >= 0.5 * w):
            raise ParameterError("change_age_s", ca, f"within [epsilon_s, window_s / 2) = [{eps:.6g}, {0.5 * w:.6g}) s")
        _set(self, "change_age_s", ca)
        _set(self, "change_hold_s", _check_nonneg("change_hold_s", self.change_hold_s))
        me = check_finite("min_excitation_m", self.min_excitation_m)
        if me <= 0.0:
            raise ParameterError("min_excitation_m", me, "> 0 m")
        _set(self, "min_excitation_m", me)
        if self.order not in (2, 3) or isinstance(self.order, bool):
            raise ParameterError("order", self.order, "2 or 3")
        _set(self, "order", int(self.order))
        if self.mode not in ("lsq", "ratio"):
            raise ParameterError("mode", self.mode, "'lsq' or 'ratio'")
        _set(self, "estimate_damping", bool(self.estimate_damping))
        if self.estimate_damping and self.mode != "lsq":
            raise ParameterError("mode", self.mode, "'lsq' when estimate_damping is set")
        mi = check_finite("min_independence", self.min_independence)
        if not (0.0 < mi < 1.0):
            raise ParameterError("min_independence", mi, "within (0, 1)")
        _set(self, "min_independence", mi)
        mw = 8.0 * w if self.max_window_s is None else float(self.max_window_s)
        if math.isnan(mw) or mw < w:
            raise ParameterError("max_window_s", mw, f">= window_s = {w:.6g} s")
        _set(self, "max_window_s", mw)
        _set(self, "force_zoh", bool(self.force_zoh))
        ce = 20.0 * me if self.change_min_excitation_m is None else check_finite(
            "change_min_excitation_m", self.change_min_excitation_m)
        if ce < me:
            raise ParameterError("change_min_excitation_m", ce, f">= min_excitation_m = {me:.6g} m")
        _set(self, "change_min_excitation_m", ce)

    def pack(self) -> np.ndarray:
        """The parameter array ``p`` of :func:`ident_step` (read-only, ``P_SIZE`` floats)."""
        p = np.empty(P_SIZE)
        p[P_GRAVITY] = self.gravity_m_s2
        p[P_DAMPING] = self.damping_N_s_m
        p[P_EPSILON] = self.epsilon_s
        p[P_WINDOW] = self.window_s
        p[P_CHANGE_TOL] = self.change_tol
        p[P_CHANGE_AGE] = self.change_age_s
        p[P_CHANGE_HOLD] = self.change_hold_s
        p[P_MIN_EXCITATION] = self.min_excitation_m
        p[P_MASS_GUESS] = self.mass_guess_kg
        p[P_ORDER] = float(self.order)
        p[P_MODE] = MODE_LSQ if self.mode == "lsq" else MODE_RATIO
        p[P_EST_DAMPING] = 1.0 if self.estimate_damping else 0.0
        p[P_MIN_INDEPENDENCE] = self.min_independence
        p[P_MAX_AGE] = self.max_window_s
        p[P_FORCE_ZOH] = 1.0 if self.force_zoh else 0.0
        p[P_CHANGE_EXC] = self.change_min_excitation_m
        p.setflags(write=False)
        return p


class AlgebraicIdentifier:
    """Streaming mass identifier for one actuator (wraps :func:`ident_step`).

    Parameters
    ----------
    params : IdentifierParams, optional
        Settings; defaults ``IdentifierParams()``.
    t0 : float, optional
        Reset time [s]; default: start at the first sample.

    Examples
    --------
    >>> ident = AlgebraicIdentifier(IdentifierParams(gravity_m_s2=9.81, mass_guess_kg=8.0))
    >>> m, status = ident.step(0.0, 0.01, 29.4)  # doctest: +SKIP
    """

    state_size: int = STATE_SIZE

    def __init__(self, params: IdentifierParams | None = None, *, t0: float | None = None) -> None:
        self.params = params if params is not None else IdentifierParams()
        self._p = self.params.pack()
        self._s = np.empty(STATE_SIZE)
        self.reset(t0)

    def pack(self) -> np.ndarray:
        """Packed parameters ``p`` for :func:`ident_step`."""
        return self._p

    def new_state(self, t0: float = -math.inf) -> np.ndarray:
        """A fresh state array reset at ``t0`` (for an external numba engine)."""
        s = np.empty(STATE_SIZE)
        ident_reset(self._p, s, float(t0))
        return s

    def reset(self, t0: float | None = None) -> None:
        """Forget everything; integrate from the first sample at or after ``t0`` [s]."""
        t = -math.inf if t0 is None else check_finite("t0", t0)
        ident_reset(self._p, self._s, t)

    def step(self, t: float, x: float, u: float) -> tuple[float, IdentStatus]:
        """Process one sample; returns ``(mass_kg, status)``.

        Raises
        ------
        ParameterError
            ``t``, ``x`` or ``u`` not finite, or ``t`` not after the previous sample.
        """
        t = check_finite("t", t)
        x = check_finite("x", x)
        u = check_finite("u", u)
        t_last = self._s[S_T_LAST]
        if t <= t_last:
            raise ParameterError("t", t, f"> {t_last:.9g} s, the previous sample time (dt > 0)")
        m = ident_step(self._p, self._s, t, x, u)
        return float(m), IdentStatus(int(self._s[S_STATUS]))

    @property
    def state(self) -> np.ndarray:
        """A copy of the state array (layout in the module docstring)."""
        return self._s.copy()

    @property
    def mass_kg(self) -> float:
        return float(self._s[S_MASS])

    @property
    def damping_N_s_m(self) -> float:
        return float(self._s[S_DAMPING])

    @property
    def status(self) -> IdentStatus:
        return IdentStatus(int(self._s[S_STATUS]))

    @property
    def change_restarts(self) -> int:
        """Number of restarts fired by the change test since reset."""
        return int(self._s[S_N_CHANGE])

    @property
    def periodic_restarts(self) -> int:
        return int(self._s[S_N_PERIODIC])

    @property
    def last_change_time_s(self) -> float:
        """Time of the last change-triggered restart [s] (NaN if none)."""
        return float(self._s[S_T_CHANGE])


@dataclass(frozen=True)
class IdentificationTrace:
    """Per-sample output of :func:`identify_offline` with ``full=True``."""

    mass_kg: np.ndarray  # (N,)
    damping_N_s_m: np.ndarray  # (N,)
    status: np.ndarray  # (N,) IdentStatus codes


def identify_offline(
    t: ArrayLike, x: ArrayLike, u: ArrayLike, params: IdentifierParams | None = None, *,
    t0: float | None = None, full: bool = False,
) -> np.ndarray | IdentificationTrace:
    """Run the identifier over recorded samples (the kernel, looped in numba).

    Parameters
    ----------
    t : array_like (N,)
        Sample times [s], finite and strictly increasing.
    x : array_like (N,)
        Measured positions [m].
    u : array_like (N,)
        Applied forces [N].
    params : IdentifierParams, optional
    t0 : float, optional
        Reset time [s]; default ``t[0]``.
    full : bool
        Return an :class:`IdentificationTrace` instead of the mass array.

    Returns
    -------
    ndarray (N,) or IdentificationTrace
        Mass estimate after each sample [kg].

    Raises
    ------
    ParameterError
        Shapes differ, a value is not finite, or ``t`` is not strictly increasing.
    """
    params = params if params is not None else IdentifierParams()
    arrs = []
    for name, a in (("t", t), ("x", x), ("u", u)):
        v = np.ascontiguousarray(a, dtype=float)
        if v.ndim != 1:
            raise ParameterError(f"{name}.shape", v.shape, "one-dimensional (N,)")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise ParameterError(f"{name}[{bad[0]}]", float(v[bad[0]]), "a finite number")
        arrs.append(v)
    tt, xx, uu = arrs
    if not (tt.shape == xx.shape == uu.shape):
        raise ParameterError("x.shape, u.shape", (xx.shape, uu.shape), f"equal to t.shape = {tt.shape}")
    if tt.size > 1:
        d = np.diff(tt)
        bad = np.flatnonzero(~(d > 0.0))
        if bad.size:
            k = int(bad[0]) + 1
            raise ParameterError(f"t[{k}]", float(tt[k]), f"> t[{k - 1}] = {tt[k - 1]:.9g} s (dt > 0)")
    p = params.pack()
    s = np.empty(STATE_SIZE)
    start = (float(tt[0]) if tt.size else 0.0) if t0 is None else check_finite("t0", t0)
    ident_reset(p, s, start)
    n = tt.size
    mass = np.empty(n)
    damping = np.empty(n)
    status = np.empty(n, dtype=np.int8)
    _run(p, s, tt, xx, uu, mass, damping, status)
    if full:
        return IdentificationTrace(mass_kg=mass, damping_N_s_m=damping, status=status)
    return mass
