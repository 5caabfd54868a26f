"""Singularity measures of the exact model and of the thesis's A and B (4.27)-(4.29).

Measures evaluated at each pose of a grid (vectorised):

* ``wrench_sigma_min``, ``wrench_cond``: smallest singular value and condition
  number of the 6x6 unit-wrench matrix ``W`` of the three actuation and three
  constraint wrenches, with moments divided by ``h`` (dimensionless). A zero
  means a parallel (type II) or constraint singularity: the platform can move
  with the actuators locked.
* ``constraint_sigma_min``: of the 3x6 constraint-wrench block alone. A zero is
  a constraint singularity (the legs' constraints stop removing 3 DOF).
* ``det_J_inv_rel``: ``det J_inv`` relative to its value at home (type II in
  the 3-DOF model, ``l' = J_inv q'``).
* ``det_A_norm``, ``det_B_norm``: ``det A / H^6`` and ``det B / H^3`` of the
  leg-angle formulation (4.27). ``A = df/dphi`` singular: direct singularity;
  ``B = df/dl`` singular: inverse singularity *of that formulation*. For
  ``H = h`` ``det B`` vanishes at the level home pose: the leg angles are not
  a valid set of output coordinates there (heave leaves every ``phi_i`` at
  90 deg), not a singularity of the mechanism. Evaluated for any layout
  with the generalised (4.12)/(4.13).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from helideck.kinematics.exact import ExactKinematics, Status
from helideck.kinematics.jacobian import jacobians

__all__ = [
    "SingularityMap", "SingularityRay", "leg_angle_matrices", "nearest_singularity", "singularity_measures",
    "singularity_map",
]


def leg_angle_matrices(kin: ExactKinematics, lengths: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A = df/dphi`` and ``B = df/dl`` of the generalised (4.12), shapes (..., 3, 3).

    ``f_k = |B_i - B_j|^2 - |b_i - b_j|^2`` for ``(i, j) = (1,2), (2,3), (3,1)``;
    ``B_i = a_i + l_i (cos phi_i w_i + sin phi_i e_z)``.
    """
    g = kin.design.geometry
    a, w = np.asarray(g.a_B), np.asarray(g.w_B)
    ez = np.array([0.0, 0.0, 1.0])
    c, s = np.cos(phi)[..., None], np.sin(phi)[..., None]
    dir_ = c * w + s * ez  # dB_i/dl_i
    tan_ = lengths[..., None] * (-s * w + c * ez)  # dB_i/dphi_i
    Bp = a + lengths[..., None] * dir_
    A = np.zeros(phi.shape[:-1] + (3, 3))
    Bm = np.zeros_like(A)
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        d = Bp[..., i, :] - Bp[..., j, :]
        A[..., k, i] = 2 * np.einsum("...k,...k->...", d, tan_[..., i, :])
        A[..., k, j] = -2 * np.einsum("...k,...k->...", d, tan_[..., j, :])
        Bm[..., k, i] = 2 * np.einsum("...k,...k->...", d, dir_[..., i, :])
        Bm[..., k, j] = -2 * np.einsum("...k,...k->...", d, dir_[..., j, :])
    return A, Bm


def singularity_measures(kin: ExactKinematics, pose: np.ndarray) -> dict[str, np.ndarray]:
    """All measures at poses (N, 6) that satisfy the constraints."""
    g = kin.design.geometry
    pose = np.asarray(pose, float).reshape(-1, 6)
    jac = jacobians(g, pose)
    Ws = jac.W.copy()
    Ws[..., 3:] /= g.platform_radius_m
    sv = np.linalg.svd(Ws, compute_uv=False)
    sv_c = np.linalg.svd(Ws[..., 3:, :], compute_uv=False)
    home = kin.home()
    jac_h = jacobians(g, home.pose)
    lengths = np.linalg.norm(
        pose[:, None, :3] + np.einsum("nij,kj->nki", _R(pose), g.b_P) - g.a_B, axis=-1
    )
    phi = kin.leg_angles(pose)
    A, B = leg_angle_matrices(kin, lengths, phi)
    return {
        "wrench_sigma_min": sv[:, -1],
        "wrench_cond": sv[:, 0] / sv[:, -1],
        "constraint_sigma_min": sv_c[:, -1],
        "det_J_inv_rel": np.linalg.det(jac.J_inv) / np.linalg.det(jac_h.J_inv),
        "det_A_norm": np.linalg.det(A) / g.base_radius_m**6,
        "det_B_norm": np.linalg.det(B) / g.base_radius_m**3,
    }


def _R(pose: np.ndarray) -> np.ndarray:
    from helideck.kinematics.rotations import rpy_to_matrix

    return rpy_to_matrix(pose[:, 3], pose[:, 4], pose[:, 5])


@dataclass(frozen=True)
class SingularityMap:
    """Measures over an (alpha, beta) grid at one height."""

    design: str
    z_m: float
    alpha_rad: np.ndarray  # (na,)
    beta_rad: np.ndarray  # (nb,)
    reachable: np.ndarray  # (na, nb) bool: IK ok and legs within the stroke
    measures: dict[str, np.ndarray]  # each (na, nb); NaN where IK fails

    def min_in_workspace(self, key: str) -> float:
        v = self.measures[key][self.reachable]
        return float(np.nanmin(np.abs(v))) if v.size else float("nan")

    def max_in_workspace(self, key: str) -> float:
        v = self.measures[key][self.reachable]
        return float(np.nanmax(np.abs(v))) if v.size else float("nan")


def singularity_map(
    kin: ExactKinematics,
    z_m: float,
    alpha_rad: np.ndarray,
    beta_rad: np.ndarray,
    stroke_m: float | None = None,
) -> SingularityMap:
    """Evaluate :func:`singularity_measures` on a grid; ``reachable`` uses ``stroke_m``."""
    A, Bg = np.meshgrid(alpha_rad, beta_rad, indexing="ij")
    q = np.column_stack([np.full(A.size, z_m), A.ravel(), Bg.ravel()])
    res = kin.ik_batch(q)
    ok = res.status == Status.OK
    lo, hi = kin.design.limits.leg_range_m(stroke_m)
    inside = ok & np.all((res.lengths >= lo) & (res.lengths <= hi), axis=1)
    meas = {}
    m_ok = singularity_measures(kin, res.pose[ok])
    for k, v in m_ok.items():
        full = np.full(A.size, np.nan)
        full[ok] = v
        meas[k] = full.reshape(A.shape)
    return SingularityMap(kin.design.name, float(z_m), np.asarray(alpha_rad), np.asarray(beta_rad),
                          inside.reshape(A.shape), meas)


@dataclass(frozen=True)
class SingularityRay:
    """Nearest singularity from the level pose along rays in the (alpha, beta) plane."""

    z_m: float
    tilt_rad: float  # smallest |(alpha, beta)| at which a singularity is met (inf: none up to max_tilt)
    direction_rad: float  # atan2(beta, alpha) of that ray
    kind: str  # "actuation" (det J_inv sign change), "wrench" (sigma_min below threshold), "assembly" or "none"


def nearest_singularity(
    kin: ExactKinematics,
    z_m: float,
    *,
    n_dirs: int = 72,
    max_tilt_rad: float = np.radians(80.0),
    step_rad: float = np.radians(0.05),
    sigma_threshold: float = 1e-3,
) -> SingularityRay:
    """Walk rays ``(alpha, beta) = t (cos d, sin d)`` from level, stroke ignored.

    Reports the first ``t`` where ``det J_inv`` changes sign, the scaled wrench
    matrix's smallest singular value drops below ``sigma_threshold``, or the
    IK stops existing.
    """
    t = np.arange(0.0, max_tilt_rad + step_rad, step_rad)
    best = SingularityRay(float(z_m), float("inf"), 0.0, "none")
    d = np.linspace(0.0, 2 * np.pi, n_dirs, endpoint=False)
    T, Dd = np.meshgrid(t, d, indexing="ij")  # (nt, nd)
    q = np.column_stack([np.full(T.size, z_m), (T * np.cos(Dd)).ravel(), (T * np.sin(Dd)).ravel()])
    res = kin.ik_batch(q)
    ok = (res.status == Status.OK).reshape(T.shape)
    sig = np.full(T.size, np.nan)
    det = np.full(T.size, np.nan)
    if ok.any():
        m = singularity_measures(kin, res.pose[ok.ravel()])
        sig[ok.ravel()] = m["wrench_sigma_min"]
        det[ok.ravel()] = m["det_J_inv_rel"]
    sig = sig.reshape(T.shape)
    det = det.reshape(T.shape)
    for j in range(n_dirs):
        for i in range(1, t.size):
            kind = None
            if not ok[i, j]:
                kind = "assembly"
            elif sig[i, j] < sigma_threshold:
                kind = "wrench"
            elif np.sign(det[i, j]) != np.sign(det[0, j]):
                kind = "actuation"
            if kind is not None:
                if t[i] < best.tilt_rad:
                    best = SingularityRay(float(z_m), float(t[i]), float(d[j]), kind)
                break
    return best
