"""The published model against the thesis's own tables (Table 5.1, 5.2) and against itself."""

import math

import numpy as np
import pytest

from helideck.errors import ParameterError
from helideck.kinematics.thesis import ThesisModel
from helideck.studies import thesis_data as T


@pytest.fixture(scope="module")
def tm(proto):
    return ThesisModel(proto)


def _lengths():
    L = np.array(T.TABLE_5_1_LENGTHS_PRINTED, float)
    i, j, v = T.TABLE_5_1_MISPRINT
    L[i, j] = v
    return L


def test_table_5_1_to_four_decimals(tm):
    """Table 5.1: the published IK reproduces every printed length to 4 decimals (row 6 l3 = 0.7101)."""
    L_pub = _lengths()
    for k, (a, b) in enumerate(T.TABLE_5_1_ANGLES_DEG):
        L, _ = tm.ik(math.radians(a), math.radians(b))
        assert np.round(L, 4) == pytest.approx(L_pub[k], abs=1e-12), f"row {k + 1}"


def test_table_5_1_row6_is_a_misprint(tm):
    L, _ = tm.ik(math.radians(10), math.radians(5))
    assert abs(L[2] - 0.7071) > 2e-3 and abs(L[2] - 0.7101) < 5e-5


def test_expanded_4_11_equals_vector_form_4_10(tm):
    rng = np.random.default_rng(1)
    a, b = rng.uniform(-0.3, 0.3, (2, 200))
    L, _ = tm.ik(a, b)
    assert tm.ik_scalar_4_11(a, b) == pytest.approx(L, abs=1e-12)


def test_ijars_paper_l3_has_sign_typo(tm):
    """The IJARS paper prints l3 with (cos b sin a sin t - sin b cos t); only (4.11)'s '+' matches (4.10)."""
    H, h, p, t = tm.H, tm.h, tm.p, tm.theta
    a, b = math.radians(0), math.radians(15)
    base = h * h + H * H + p * p
    ca, sa, cb, sb, ct, st = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(t), math.sin(t)
    l3_paper = math.sqrt(base + 2 * H * p * (cb * sa * st - sb * ct)
                         - 2 * H * h * (ca - ca * ct**2 + cb * ct**2 - sa * sb * ct * st))
    L, _ = tm.ik(a, b)
    assert abs(l3_paper - L[2]) > 0.1


def test_table_5_2_phi_and_angles(tm):
    """Table 5.2 from the printed lengths: phi within 0.01 deg, alpha and beta within 0.02 deg."""
    L = _lengths()
    for k, row in enumerate(T.TABLE_5_2):
        r = tm.fk(L[k], iterations=10)
        phi = np.degrees(r.leg_angles)
        assert phi == pytest.approx(row[:3], abs=0.01), f"row {k + 1} phi"
        assert math.degrees(r.alpha) == pytest.approx(row[3], abs=0.02), f"row {k + 1} alpha"
        assert math.degrees(r.beta) == pytest.approx(row[4], abs=0.02), f"row {k + 1} beta"


def test_thesis_fk_iteration_5_is_converged(tm):
    """§4.3.2.1: 'constant from iteration 5'."""
    L = _lengths()
    for k in range(len(L)):
        r5 = tm.fk(L[k], iterations=5)
        r10 = tm.fk(L[k], iterations=10)
        assert r5.leg_angles == pytest.approx(r10.leg_angles, abs=1e-9)
        assert r10.residual < 1e-14


def test_printed_4_15_does_not_vanish_at_the_solution(tm):
    """The printed f2 (minus on a squared distance) and f3 (sign of l3 cos phi3) are typos."""
    L = _lengths()[2]
    r = tm.fk(L)
    f_fixed = tm.residuals(r.leg_angles, L)
    f_printed = tm.residuals_as_printed(r.leg_angles, L)
    assert np.abs(f_fixed).max() < 1e-14
    assert abs(f_printed[0]) < 1e-14  # f1 is printed correctly
    assert abs(f_printed[1]) > 1e-3 and abs(f_printed[2]) > 1e-2


def test_matrix_A_and_B_are_the_derivatives(tm):
    rng = np.random.default_rng(3)
    for _ in range(20):
        phi = rng.uniform(1.3, 1.8, 3)
        L = rng.uniform(0.5, 0.72, 3)
        eps = 1e-6
        A_fd = np.empty((3, 3))
        B_fd = np.empty((3, 3))
        for j in range(3):
            d = np.zeros(3)
            d[j] = eps
            A_fd[:, j] = (tm.residuals(phi + d, L) - tm.residuals(phi - d, L)) / (2 * eps)
            B_fd[:, j] = (tm.residuals(phi, L + d) - tm.residuals(phi, L - d)) / (2 * eps)
        assert tm.matrix_A(phi, L) == pytest.approx(A_fd, abs=1e-7)
        assert tm.matrix_B(phi, L) == pytest.approx(B_fd, abs=1e-7)
        # sparsity pattern (4.18)
        assert tm.matrix_A(phi, L)[[0, 1, 2], [2, 0, 1]] == pytest.approx([0, 0, 0])


def test_printed_alpha_formula_returns_supplement(tm, kin):
    L = kin.ik(0.6131, math.radians(12), math.radians(4)).lengths
    a_pr, b_pr = tm.fk(L, angles="printed").alpha, tm.fk(L, angles="printed").beta
    assert math.degrees(a_pr) == pytest.approx(180 - 12, abs=1e-9)
    assert math.degrees(b_pr) == pytest.approx(4, abs=1e-9)


@pytest.mark.parametrize("a, b", [(-10, 5), (10, -5), (-12, -7), (0, -14)])
def test_arccos_loses_sign_signed_fix_keeps_it(tm, kin, a, b):
    L = kin.ik(0.6131, math.radians(a), math.radians(b)).lengths
    table = tm.fk(L, angles="table")
    signed = tm.fk(L, angles="signed")
    assert math.degrees(table.alpha) == pytest.approx(abs(a), abs=1e-9)
    assert math.degrees(table.beta) == pytest.approx(abs(b), abs=1e-9)
    assert math.degrees(signed.alpha) == pytest.approx(a, abs=1e-9)
    assert math.degrees(signed.beta) == pytest.approx(b, abs=1e-9)


def test_thesis_model_refuses_other_layouts(conv):
    with pytest.raises(ParameterError, match="orientation"):
        ThesisModel(conv)
