"""The thesis's published kinematic model, kept as printed (with typo fixes noted).

This is the reference the thesis's tables were computed with. It is *not* the
mechanism's true kinematics: the published IK places the platform centre at
``P = p R e_z`` (4.7), which violates the revolute-joint constraints. Compare
with :mod:`helideck.kinematics.exact`; ``docs/kinematics.md`` lists every
difference.

Equation numbers are the thesis's (Ch. 4):

* IK: (4.7) platform centre, (4.8) joints, (4.9) rotation, (4.10) loop closure;
  :func:`ik_scalar_4_11` evaluates the expanded form (4.11) (which agrees with
  (4.10); the IJARS paper's l3 has a sign typo, ``docs/kinematics.md``).
* FK: (4.12)-(4.15) triangle-side equations in the leg angles, (4.16)-(4.20)
  Newton-Kantorovich with Cramer's rule, (4.21)-(4.25) angles by arccos.
* Singularities: the matrices ``A`` and ``B`` of (4.27)-(4.29).

Printed typos corrected here (the printed forms are kept as ``*_as_printed``):

* (4.15) ``f2``: the z term is printed with a minus sign; it is a squared
  distance, so ``+``.
* (4.15) ``f3``: the y term is printed ``(-sqrt3/2 H - l3 cos phi3)``; with
  (4.13) it is ``y_B1 - y_B3 = -sqrt3/2 H + l3 cos phi3``. The printed
  derivatives (4.17) agree with the corrected form.
* (4.17) ``df2/dphi2`` and ``df2/dphi3`` miss a ``sin``.
* (4.29) ``b22``, ``b23`` carry an extra factor ``l2`` / ``l3`` (dimensionally
  wrong), and the whole ``B`` is ``-df/dl``, so (4.27) ``A phi' + B l' = 0``
  has the wrong sign for ``B``. We use ``B = df/dl``.
* (4.23) as printed, ``acos((y_B2 - PM_y)/d1)``, returns ``180 deg - |alpha|``; the
  tables imply its supplement. Both (4.23) and (4.25) lose the sign of the angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from helideck.errors import ConvergenceError, ParameterError, check_finite
from helideck.kinematics.rotations import rpy_to_matrix
from helideck.params.records import Design, Orientation

__all__ = ["ThesisModel", "ThesisFK"]

_S3 = math.sqrt(3.0)


@dataclass(frozen=True)
class ThesisFK:
    """Result of the published FK."""

    leg_angles: np.ndarray  # phi_i [rad]
    alpha: float  # [rad], by the convention chosen in ThesisModel.fk
    beta: float
    points: np.ndarray  # B_i (3, 3) [m] from (4.13)
    iterations: int
    residual: float  # max |f_k| after the last iteration [m^2]


class ThesisModel:
    """The published model for a design with the thesis's leg orientation.

    Parameters
    ----------
    design : Design
        Uses ``H``, ``h``, ``p = home_height_m`` and ``theta``. Only the
        ``helideck`` orientation is described by (4.13).
    """

    def __init__(self, design: Design) -> None:
        g = design.geometry
        if g.orientation is not Orientation.HELIDECK:
            raise ParameterError("orientation", g.orientation.value, "'helideck' for the thesis model (4.13)")
        if abs(g.theta_rad - math.pi / 3) > 1e-12:
            raise ParameterError("theta_rad", g.theta_rad, "pi/3: (4.13)-(4.15) assume theta = 60 deg")
        self.design = design
        self.H = g.base_radius_m
        self.h = g.platform_radius_m
        self.p = g.home_height_m
        self.theta = g.theta_rad
        self.a = np.array(g.a_B)
        self.b = np.array(g.b_P)

    # ---------------------------------------------------------------- IK
    def centre(self, alpha: ArrayLike, beta: ArrayLike, p: float | None = None) -> np.ndarray:
        """Published platform centre (4.7): ``P = p [sin b, -cos b sin a, cos b cos a]``."""
        pp = self.p if p is None else float(p)
        a = np.asarray(alpha, float)
        b = np.asarray(beta, float)
        return pp * np.stack([np.sin(b), -np.cos(b) * np.sin(a), np.cos(b) * np.cos(a)], axis=-1)

    def ik(self, alpha: ArrayLike, beta: ArrayLike, p: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Published IK (4.10) with (4.7)-(4.9), gamma = 0.

        Returns ``(lengths (..., 3), pose (..., 6))`` where ``pose`` is the
        published ``[P_x, P_y, P_z, alpha, beta, 0]``.
        """
        a = np.asarray(alpha, float)
        b = np.asarray(beta, float)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ParameterError("roll/pitch", float(np.sum(a) + np.sum(b)), "finite numbers")
        P = self.centre(a, b, p)
        R = rpy_to_matrix(a, b, 0.0)
        Bw = P[..., None, :] + np.einsum("...ij,kj->...ki", R, self.b)
        L = np.linalg.norm(Bw - self.a, axis=-1)
        pose = np.concatenate([P, np.stack([a, b, np.zeros_like(a)], axis=-1)], axis=-1)
        return L, pose

    def ik_scalar_4_11(self, alpha: ArrayLike, beta: ArrayLike) -> np.ndarray:
        """The expanded IK (4.11) exactly as printed in the thesis."""
        H, h, p, t = self.H, self.h, self.p, self.theta
        a = np.asarray(alpha, float)
        b = np.asarray(beta, float)
        ca, sa, cb, sb, ct, st = np.cos(a), np.sin(a), np.cos(b), np.sin(b), math.cos(t), math.sin(t)
        base = h * h + H * H + p * p
        l1 = base - 2 * H * p * sb - 2 * H * h * cb
        l2 = (base - 2 * H * p * (cb * sa * st - sb * ct)
              - 2 * H * h * (ca - ca * ct**2 + cb * ct**2 + sa * sb * ct * st))
        l3 = (base + 2 * H * p * (cb * sa * st + sb * ct)
              - 2 * H * h * (ca - ca * ct**2 + cb * ct**2 - sa * sb * ct * st))
        return np.sqrt(np.stack([l1, l2, l3], axis=-1))

    # ---------------------------------------------------------------- FK
    def points(self, phi: ArrayLike, lengths: ArrayLike) -> np.ndarray:
        """Joint centres ``B_i`` of (4.13), shape (..., 3, 3)."""
        H = self.H
        f = np.asarray(phi, float)
        l = np.asarray(lengths, float)
        c, s = np.cos(f), np.sin(f)
        z0 = np.zeros_like(c[..., 0])
        B1 = np.stack([H - l[..., 0] * c[..., 0], z0, l[..., 0] * s[..., 0]], axis=-1)
        B2 = np.stack([-0.5 * H + z0, -0.5 * _S3 * H + l[..., 1] * c[..., 1], l[..., 1] * s[..., 1]], axis=-1)
        B3 = np.stack([-0.5 * H + z0, 0.5 * _S3 * H - l[..., 2] * c[..., 2], l[..., 2] * s[..., 2]], axis=-1)
        return np.stack([B1, B2, B3], axis=-2)

    def residuals(self, phi: ArrayLike, lengths: ArrayLike) -> np.ndarray:
        """(4.15) with the typos corrected (see module docstring) [m^2]."""
        H, h = self.H, self.h
        f = np.asarray(phi, float)
        l = np.asarray(lengths, float)
        c, s = np.cos(f), np.sin(f)
        l1, l2, l3 = l[..., 0], l[..., 1], l[..., 2]
        c1, c2, c3, s1, s2, s3 = c[..., 0], c[..., 1], c[..., 2], s[..., 0], s[..., 1], s[..., 2]
        f1 = (-1.5 * H + l1 * c1) ** 2 + (-0.5 * _S3 * H + l2 * c2) ** 2 + (l2 * s2 - l1 * s1) ** 2 - 3 * h * h
        f2 = (_S3 * H - l3 * c3 - l2 * c2) ** 2 + (l3 * s3 - l2 * s2) ** 2 - 3 * h * h
        f3 = (1.5 * H - l1 * c1) ** 2 + (-0.5 * _S3 * H + l3 * c3) ** 2 + (l1 * s1 - l3 * s3) ** 2 - 3 * h * h
        return np.stack([f1, f2, f3], axis=-1)

    def residuals_as_printed(self, phi: ArrayLike, lengths: ArrayLike) -> np.ndarray:
        """(4.15) exactly as printed, typos included (for the record)."""
        H, h = self.H, self.h
        f = np.asarray(phi, float)
        l = np.asarray(lengths, float)
        c, s = np.cos(f), np.sin(f)
        l1, l2, l3 = l[..., 0], l[..., 1], l[..., 2]
        c1, c2, c3, s1, s2, s3 = c[..., 0], c[..., 1], c[..., 2], s[..., 0], s[..., 1], s[..., 2]
        f1 = (-0.5 * H - H + l1 * c1) ** 2 + (-0.5 * _S3 * H + l2 * c2) ** 2 + (l2 * s2 - l1 * s1) ** 2 - 3 * h * h
        f2 = ((-0.5 * H + 0.5 * H) ** 2 + (0.5 * _S3 * H - l3 * c3 + 0.5 * _S3 * H - l2 * c2) ** 2
              - (l3 * s3 - l2 * s2) ** 2 - 3 * h * h)
        f3 = (H - l1 * c1 + 0.5 * H) ** 2 + (-0.5 * _S3 * H - l3 * c3) ** 2 + (l1 * s1 - l3 * s3) ** 2 - 3 * h * h
        return np.stack([f1, f2, f3], axis=-1)

    def matrix_A(self, phi: ArrayLike, lengths: ArrayLike) -> np.ndarray:
        """``A = df/dphi`` (4.16)-(4.17), (4.29); pattern (4.18). Shape (..., 3, 3) [m^2/rad]."""
        H = self.H
        f = np.asarray(phi, float)
        l = np.asarray(lengths, float)
        c, s = np.cos(f), np.sin(f)
        l1, l2, l3 = l[..., 0], l[..., 1], l[..., 2]
        c1, c2, c3, s1, s2, s3 = c[..., 0], c[..., 1], c[..., 2], s[..., 0], s[..., 1], s[..., 2]
        A = np.zeros(f.shape[:-1] + (3, 3))
        A[..., 0, 0] = 3 * H * l1 * s1 - 2 * l1 * l2 * c1 * s2
        A[..., 0, 1] = _S3 * H * l2 * s2 - 2 * l1 * l2 * s1 * c2
        A[..., 1, 1] = 2 * _S3 * H * l2 * s2 - 2 * l2 * l3 * np.sin(f[..., 1] + f[..., 2])
        A[..., 1, 2] = 2 * _S3 * H * l3 * s3 - 2 * l2 * l3 * np.sin(f[..., 1] + f[..., 2])
        A[..., 2, 0] = 3 * H * l1 * s1 - 2 * l1 * l3 * c1 * s3
        A[..., 2, 2] = _S3 * H * l3 * s3 - 2 * l1 * l3 * s1 * c3
        return A

    def matrix_B(self, phi: ArrayLike, lengths: ArrayLike) -> np.ndarray:
        """``B = df/dl`` derived from the corrected (4.15); (4.29) prints ``-B`` with two typos [m]."""
        H = self.H
        f = np.asarray(phi, float)
        l = np.asarray(lengths, float)
        c, s = np.cos(f), np.sin(f)
        l1, l2, l3 = l[..., 0], l[..., 1], l[..., 2]
        c1, c2, c3, s1, s2, s3 = c[..., 0], c[..., 1], c[..., 2], s[..., 0], s[..., 1], s[..., 2]
        c23 = np.cos(f[..., 1] + f[..., 2])
        B = np.zeros(f.shape[:-1] + (3, 3))
        B[..., 0, 0] = -3 * H * c1 + 2 * l1 - 2 * l2 * s1 * s2
        B[..., 0, 1] = -_S3 * H * c2 + 2 * l2 - 2 * l1 * s1 * s2
        B[..., 1, 1] = -2 * _S3 * H * c2 + 2 * l2 + 2 * l3 * c23
        B[..., 1, 2] = -2 * _S3 * H * c3 + 2 * l3 + 2 * l2 * c23
        B[..., 2, 0] = -3 * H * c1 + 2 * l1 - 2 * l3 * s1 * s3
        B[..., 2, 2] = -_S3 * H * c3 + 2 * l3 - 2 * l1 * s1 * s3
        return B

    def fk(
        self,
        lengths: ArrayLike,
        *,
        iterations: int = 10,
        phi0: ArrayLike = (math.pi / 2, math.pi / 2, math.pi / 2),
        angles: str = "table",
    ) -> ThesisFK:
        """Published FK: ``iterations`` Newton-Kantorovich steps (4.20) from ``phi0``.

        Parameters
        ----------
        angles : {"table", "printed", "signed"}
            ``"printed"``: (4.23) and (4.25) literally (alpha comes out as
            ``180 deg - |alpha|``); ``"table"``: the reading that reproduces
            Table 5.2 (unsigned); ``"signed"``: the fix, exact with sign.
        """
        l = np.asarray(lengths, float).reshape(3)
        for i, v in enumerate(l):
            check_finite(f"l{i + 1}", v)
        if angles not in ("table", "printed", "signed"):
            raise ParameterError("angles", angles, "one of 'table', 'printed', 'signed'")
        phi = np.array(phi0, float).reshape(3)
        for _ in range(int(iterations)):
            f = self.residuals(phi, l)
            A = self.matrix_A(phi, l)
            a11, a12, a22, a23, a31, a33 = A[0, 0], A[0, 1], A[1, 1], A[1, 2], A[2, 0], A[2, 2]
            det = a11 * a22 * a33 + a31 * a12 * a23  # (4.18)
            if det == 0.0 or not math.isfinite(det):
                raise ConvergenceError("thesis FK: det(A) = 0 (4.18)", iterations=_, residual=float(np.abs(f).max()))
            f1, f2, f3 = f
            d1 = -f1 * a22 * a33 + f2 * a12 * a33 - f3 * a12 * a23
            d2 = -a11 * f2 * a33 + a11 * a23 * f3 - a31 * f1 * a23
            d3 = -a11 * a22 * f3 - a31 * a12 * f2 + a31 * a22 * f1
            phi = phi + np.array([d1, d2, d3]) / det  # (4.20)
        res = float(np.abs(self.residuals(phi, l)).max())
        B = self.points(phi, l)
        alpha, beta = self.angles(B, angles)
        return ThesisFK(leg_angles=phi, alpha=alpha, beta=beta, points=B, iterations=int(iterations), residual=res)

    @staticmethod
    def angles(B: np.ndarray, convention: str = "table") -> tuple[float, float]:
        """Platform angles from the joint centres, (4.21)-(4.25)."""
        PM = 0.5 * (B[1] + B[2])  # (4.21)
        d1 = float(np.linalg.norm(B[1] - PM))  # (4.22)
        d2 = float(np.linalg.norm(B[0] - PM))  # (4.24)
        a_printed = math.acos(np.clip((B[1, 1] - PM[1]) / d1, -1, 1))  # (4.23)
        b_printed = math.pi - math.acos(np.clip((PM[0] - B[0, 0]) / d2, -1, 1))  # (4.25)
        if convention == "printed":
            return a_printed, b_printed
        if convention == "table":
            return math.pi - a_printed, b_printed
        # signed: y_P = (B3 - B2)/|.| = (0, cos a, sin a); x_P = (B1 - PM)/|.| = (cos b, sin a sin b, -cos a sin b)
        e = B[2] - B[1]
        alpha = math.atan2(e[2], e[1])
        x = B[0] - PM
        beta = math.atan2(math.sin(alpha) * x[1] - math.cos(alpha) * x[2], x[0])
        return alpha, beta
