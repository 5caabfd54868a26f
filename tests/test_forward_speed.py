"""The ship at forward speed (issue 16, part 1): responses solved at the encounter frequency.

References used here, none computed by the code under test:
* the single-DOF roll oscillator, whose resonance under a wave of frequency w is where the encounter
  frequency w - w^2 U cos(beta) / g equals its natural frequency, with the amplitude F / (B w_n) there;
* the Timman-Newman relations of the forward-speed coefficients, A_jk(U) = A_kj(-U), B_jk(U) = B_kj(-U),
  which the Salvesen-Tuck-Faltinsen terms must satisfy;
* the zero-speed solution of the same coefficients (:func:`helideck.sea.bem.compute_raos`);
* the kinematics of the encounter: where a narrow-band sea's energy must appear in a record, folding
  included.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from helideck.errors import ParameterError
from helideck.sea.forward_speed import MAX_FROUDE, SpeedCoefficients, encounter_raos, max_speed_m_s, stf_impedance

G = 9.80665
KN = 1852.0 / 3600.0


def _roll_oscillator(wn=0.8, zeta=0.02, f4=1.0e6, n=400):
    """Coefficients of a ship that only rolls: roll inertia 1e7 kg m^2 (added 2e6), C44 from w_n, a
    constant roll excitation, every other DOF stiff and unexcited, no couplings."""
    omega = np.linspace(0.05, 3.0, n)
    beta = np.radians(np.arange(0.0, 360.0, 15.0))
    I44, A44 = 1.0e7, 2.0e6
    M = np.diag([1e9, 1e9, 1e9, I44, 1e9, 1e9])
    C = np.diag([1e12, 1e12, 1e12, wn * wn * (I44 + A44), 1e12, 1e12])  # the others resonate at 31.6 rad/s
    A = np.zeros((n, 6, 6))
    A[:, 3, 3] = A44
    B = np.zeros((n, 6, 6))
    B44 = 2.0 * zeta * math.sqrt((I44 + A44) * C[3, 3])
    B[:, 3, 3] = B44
    F = np.zeros((n, beta.size, 6), complex)
    F[:, :, 3] = f4
    return SpeedCoefficients(omega=omega, wave_direction=beta, A=A, B=B, F=F, M=M, C=C, B_visc=np.zeros((6, 6)),
                             length_m=100.0), B44


def _omega_star(wn, U, beta):
    """The wave frequency whose encounter frequency is w_n: the root of a w^2 + w - w_n = 0 with
    a = -U cos(beta) / g (the lower root in following seas)."""
    a = -U * math.cos(beta) / G
    if abs(a) < 1e-15:
        return wn
    return (-1.0 + math.sqrt(1.0 + 4.0 * a * wn)) / (2.0 * a)


# head and bow-quartering seas at three speeds; following-quartering seas where the resonance has a single
# root in the range (near w_e,max = g / (4 U cos(beta)) two roots merge, and beyond it the roll never resonates)
@pytest.mark.parametrize("U, beta_deg", [(U, b) for U in (0.0, 3.0, 6.0) for b in (180.0, 135.0, 120.0)]
                         + [(3.0, 60.0), (2.0, 30.0), (4.0, 75.0)])
def test_a_single_dof_roll_resonates_where_the_encounter_frequency_is_its_natural_frequency(U, beta_deg):
    wn = 0.8
    coef, B44 = _roll_oscillator(wn)
    beta = math.radians(beta_deg)
    w = np.linspace(0.3, 2.5, 22001)
    X = encounter_raos(coef, w, np.full(w.size, beta), U, course_keeping_period_s=None)
    roll = np.abs(X[3])
    w_star = _omega_star(wn, U, beta)
    assert 0.3 < w_star < 2.5
    # the peak of the damped response sits at the undamped resonance to O(zeta^2); the grid is 1e-4 rad/s
    assert abs(w[np.argmax(roll)] - w_star) < 2e-3 * w_star, (w[np.argmax(roll)], w_star)
    # at the resonance |X| = F / (B w_n): the roll is excited at w, and responds at w_e = w_n
    X_star = encounter_raos(coef, np.array([w_star]), np.array([beta]), U, course_keeping_period_s=None)
    assert abs(abs(X_star[3, 0]) - 1.0e6 / (B44 * wn)) < 1e-9 * 1.0e6 / (B44 * wn)
    # and the other DOFs stay still (no coupling in this ship)
    assert np.max(np.abs(X[[0, 1, 2, 4, 5]])) < 1e-12


def test_the_zero_speed_solution_is_the_coefficients_own_at_their_frequencies():
    """At U = 0, on the BEM grid, the encounter-frequency solution is the zero-speed one of the same
    coefficients (helideck.sea.bem.compute_raos), to 1e-9 relative."""
    from helideck.sea.bem import compute_raos
    from helideck.sea.rao import load_shipped

    rs = load_shipped()
    coef = rs.speed_coefficients
    ratio = float(rs.attrs["roll_damping_ratio"])
    ref = compute_raos(rs.coefficients, roll_damping_ratio=ratio)  # (n_w, n_b, 6)
    ww, bb = np.meshgrid(coef.omega, coef.wave_direction, indexing="ij")
    X = encounter_raos(coef, ww.ravel(), bb.ravel(), 0.0).T.reshape(ref.shape)
    scale = np.max(np.abs(ref), axis=(0, 1))
    assert np.max(np.abs(X - ref) / scale) < 1e-9
    assert np.max(np.abs(X - rs.rao) / scale) < 1e-9  # and the shipped table is that solution


def test_the_speed_terms_satisfy_the_timman_newman_relations():
    """Z_jk(U) = Z_kj(-U) for the Salvesen-Tuck-Faltinsen terms (with symmetric zero-speed A and B),
    at frequencies of both signs; and Z(-w_e) = conj(Z(w_e)) (a real system)."""
    rng = np.random.default_rng(16)
    n = 50
    A = rng.uniform(1e5, 1e7, (n, 6, 6))
    A = 0.5 * (A + A.transpose(0, 2, 1))
    B = rng.uniform(1e4, 1e6, (n, 6, 6))
    B = 0.5 * (B + B.transpose(0, 2, 1))
    we = rng.uniform(0.1, 2.0, n) * rng.choice([-1.0, 1.0], n)
    for U in (2.0, 7.5):
        Zp = stf_impedance(we, A, B, U, lateral=True)
        Zm = stf_impedance(we, A, B, -U, lateral=True)
        assert np.allclose(Zp, Zm.transpose(0, 2, 1), rtol=1e-12, atol=0)
        assert np.allclose(stf_impedance(-we, A, B, U, lateral=True), np.conj(Zp), rtol=1e-12, atol=0)
        assert np.count_nonzero(np.abs(Zp).sum(axis=0) > 0) == 8  # 35, 53, 55, 26, 62, 66, 46, 64
        Zv = stf_impedance(we, A, B, U)  # what the responses use: the vertical plane
        assert np.count_nonzero(np.abs(Zv).sum(axis=0) > 0) == 3 and np.array_equal(Zv[:, 2:5:2, 2:5:2], Zp[:, 2:5:2, 2:5:2])


def test_the_shipped_ship_rolls_most_where_the_encounter_frequency_meets_its_roll_period():
    """The shipped Sierra-class set at 10 kn in bow-quartering seas: the roll RAO over the wave frequency
    peaks within 3 % of the wave frequency whose encounter frequency is the roll natural frequency
    (7.36 s with the BEM added inertia); at 0 kn it peaks at the natural frequency itself."""
    from helideck.sea.rao import load_shipped

    rs = load_shipped()
    wn = 2 * math.pi / float(rs.attrs["natural_period_roll_s"])
    w = np.linspace(0.4, 1.2, 4001)
    for U, beta_deg in ((10 * KN, 135.0), (10 * KN, 120.0), (0.0, 135.0), (15 * KN, 150.0)):
        beta = math.radians(beta_deg)
        roll = np.abs(rs.interp(w, np.full(w.size, beta), speed_m_s=U)[3])
        w_star = _omega_star(wn, U, beta)
        assert abs(w[np.argmax(roll)] - w_star) < 0.03 * w_star, (U, beta_deg, w[np.argmax(roll)], w_star)


def test_course_keeping_changes_nothing_above_0_3_rad_s_and_keeps_the_drift_finite():
    """The course keeping's spring and damping (ASSUMED, 150 s, 0.2), where the encounter frequency is above
    0.3 rad/s (bow-quartering, beam and stern-quartering seas at 10 kn): surge, sway, heave, roll and pitch
    change by less than 2.5 %, yaw by less than 8 %; and as w_e -> 0 (stern-quartering, near
    w = g / (2 U cos beta)) the sway and yaw stay finite."""
    from helideck.sea.rao import load_shipped

    coef = load_shipped().speed_coefficients
    U = 10 * KN
    for beta_deg in (135.0, 90.0, 45.0):
        beta = math.radians(beta_deg)
        w = np.linspace(coef.omega[0], coef.omega[-1], 3000)
        we = np.abs(w - w * w * U * math.cos(beta) / G)
        k = we > 0.3
        Xc = encounter_raos(coef, w[k], np.full(k.sum(), beta), U)
        Xn = encounter_raos(coef, w[k], np.full(k.sum(), beta), U, course_keeping_period_s=None)
        big = np.abs(Xn) > 1e-3 * np.abs(Xn).max(axis=1, keepdims=True)  # where a DOF responds at all
        rel = np.where(big, np.abs(np.abs(Xc) / np.where(big, np.abs(Xn), 1.0) - 1.0), 0.0).max(axis=1)
        assert rel[:5].max() < 0.025 and rel[5] < 0.08, (beta_deg, rel)
    beta = math.radians(45.0)
    w0 = G / (2 * U * math.cos(beta))  # w_e = 0 there
    w = np.linspace(w0 - 0.02, w0 + 0.02, 41)
    X = encounter_raos(coef, w, np.full(w.size, beta), U)
    assert np.all(np.isfinite(X)) and np.abs(X[[1, 5]]).max() < 50.0


def test_speed_outside_the_set_and_a_set_without_coefficients_are_refused():
    from helideck.sea.rao import RAOSet, load_shipped

    rs = load_shipped()
    umax = max_speed_m_s(float(rs.attrs["hull_length_m"]))
    assert umax == pytest.approx(MAX_FROUDE * math.sqrt(G * 74.4))
    with pytest.raises(ParameterError, match=r"speed_m_s = 12 is invalid: must be <= 10.8"):
        rs.interp(0.8, math.pi, speed_m_s=12.0)
    with pytest.raises(ParameterError, match="speed_m_s"):
        rs.interp(0.8, math.pi, speed_m_s=-1.0)
    table = RAOSet(rs.omega, rs.wave_direction, rs.rao, {"vessel": "table only"})
    assert np.array_equal(table.interp(0.8, math.pi), rs.interp(0.8, math.pi))
    with pytest.raises(ParameterError, match="no hydrodynamic coefficients"):
        table.interp(0.8, math.pi, speed_m_s=2.0)
    one = RAOSet(rs.omega, rs.wave_direction[[12]], rs.rao[:, [12], :], {"vessel": "head seas only"})
    assert one.check_heading(math.pi) == math.pi
    with pytest.raises(ParameterError, match="heading"):
        one.check_heading(math.radians(135.0))


def _spectrum_peak_period(x, fs):
    from scipy.signal import welch

    f, p = welch(x - x.mean(), fs=fs, nperseg=min(len(x), int(fs * 400)))
    k = int(np.argmax(p[1:])) + 1
    return 1.0 / f[k], f, p


@pytest.mark.parametrize("heading", [120.0, 135.0])
def test_seastate_roll_at_10_kn_bow_quartering_peaks_between_the_roll_and_the_encounter_periods(tmp_path, heading,
                                                                                                capsys):
    """Acceptance (issue 16): a roll record from ``helideck seastate`` (default sea, Tp 9.7 s) at 10 kn:
    its spectral peak lies between the roll natural period with added inertia (7.36 s) and the
    encounter period of the wave spectral peak, with a 10 % margin. (Before: 5.4-6.2 s, outside.)"""
    from helideck.cli.app import main
    from helideck.io.timeseries import read_deck_motion
    from helideck.sea.rao import load_shipped

    out = tmp_path / "roll.parquet"
    rc = main(["seastate", "--heading", str(heading), "--speed", "10", "--duration", "2400", "--rate", "5",
               "--seed", "3", "--out", str(out), "--plot", str(tmp_path / "p.png")])
    assert rc == 0, capsys.readouterr().err
    cols, _ = read_deck_motion(out)
    roll = cols["deck_roll_rad"]
    T_peak, _, _ = _spectrum_peak_period(roll, 5.0)
    Tn = float(load_shipped().attrs["natural_period_roll_s"])
    wp = 2 * math.pi / 9.7
    Te = 2 * math.pi / (wp - wp * wp * 10 * KN * math.cos(math.radians(heading)) / G)
    lo, hi = min(Tn, Te), max(Tn, Te)
    assert 0.9 * lo <= T_peak <= 1.1 * hi, (T_peak, Tn, Te)


def test_stern_quartering_folds_the_waves_onto_the_encounter_frequencies_it_predicts():
    """45 deg at 10 kn: w_e = w - w^2 U cos(beta) / g never exceeds g / (4 U cos(beta)) = 0.674 rad/s. Narrow
    seas at 1.0, 1.8 and 2.9 rad/s (w_e 0.63, 0.60 and -0.32: folded) put the wave elevation seen from the
    ship, and the roll, at |w_e|; the roll record's energy above the turning frequency is below 1 %."""
    from helideck.sea.deck import synthesize_ship_motion
    from helideck.sea.rao import load_shipped

    rs = load_shipped()
    U, beta = 10 * KN, math.radians(45.0)
    w_turn = G / (4 * U * math.cos(beta))
    assert w_turn == pytest.approx(0.674, abs=1e-3)
    for w0 in (1.0, 1.8, 2.9):
        S = lambda w, w0=w0: 0.5 * np.exp(-0.5 * ((w - w0) / 0.01) ** 2)  # noqa: E731
        t, x, _ = synthesize_ship_motion(S, lambda w, b: rs.interp(w, b, speed_m_s=U), beta, U, 1800.0, 4.0, 7,
                                         omega_range=(w0 - 0.06, w0 + 0.06))
        we = abs(w0 - w0 * w0 * U * math.cos(beta) / G)
        T_eta, _, _ = _spectrum_peak_period(x[0, 0], 4.0)
        assert abs(2 * math.pi / T_eta - we) < 0.02, (w0, 2 * math.pi / T_eta, we)
        if w0 == 1.8:
            _, f, p = _spectrum_peak_period(x[0, 4], 4.0)
            assert abs(2 * math.pi * f[np.argmax(p)] - we) < 0.02
    # a broad sea: nothing above the turning frequency (but the grid's half-bin)
    from helideck.sea.spectra import jonswap

    t, x, _ = synthesize_ship_motion(lambda w: jonswap(w, 3.25, 9.7, 3.3), lambda w, b: rs.interp(w, b, speed_m_s=U),
                                     beta, U, 1800.0, 4.0, 8)
    F = np.abs(np.fft.rfft(x[0, 4])) ** 2
    wk = 2 * np.pi * np.fft.rfftfreq(x.shape[2], 0.25)
    assert F[wk > 1.02 * w_turn].sum() < 0.01 * F.sum()


def test_at_zero_speed_the_results_are_those_of_the_zero_speed_table():
    """0 kn, the scenario's constant roll damping: the deck record is the one the zero-speed table gives
    (RAOSet.interp at 0 is the table's interpolation, untouched), bit for bit."""
    from helideck.sea.deck import SeaStateSpec, deck_motion, sea_state_deck_motion
    from helideck.sea.rao import load_shipped

    rs = load_shipped()
    sea = SeaStateSpec(hs_m=3.25, tp_s=9.7)
    a = sea_state_deck_motion(sea, math.radians(135.0), 0.0, 600.0, 10.0, 4, rao=rs)
    b = deck_motion(sea.spectrum_fn(), rs.interp, math.radians(135.0), 0.0, 600.0, 10.0, 4)
    assert np.array_equal(a.rpy_WS, b.rpy_WS) and np.array_equal(a.p_WD, b.p_WD)
    w = np.linspace(0.1, 2.5, 300)
    assert np.array_equal(rs.interp(w, np.pi, speed_m_s=0.0), rs.interp(w, np.pi))


def test_the_cli_refuses_a_speed_beyond_the_set_in_one_line(tmp_path, capsys):
    from helideck.cli.app import main

    rc = main(["seastate", "--speed", "25", "--out", str(tmp_path / "x.parquet")])
    out, err = capsys.readouterr()
    assert rc == 2, (out, err)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "--speed = 25" in lines[0] and "21 kn" in lines[0], err
    assert "Traceback" not in err and not (tmp_path / "x.parquet").exists()
