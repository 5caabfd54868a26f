"""Reachable workspace in (z, alpha, beta) for a stroke and joint limits (thesis §5.3, Fig. 5.6).

A pose is reachable when the exact IK exists, every leg length lies in the
stroke (centred in the physical stroke, :meth:`Limits.leg_range_m`), every leg
lies within its revolute-joint range, the platform angles are within their
limits (optional, to see the stroke-limited boundary), and, if the design sets
one, every spherical joint stays inside its cone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from helideck.errors import ParameterError, UnreachablePoseError
from helideck.kinematics.exact import ExactKinematics, Status
from helideck.kinematics.rotations import rpy_to_matrix

__all__ = ["Workspace", "RangeRow", "reachable", "workspace", "heave_range"]


def reachable(
    kin: ExactKinematics,
    q: np.ndarray,
    stroke_m: float | None = None,
    *,
    angle_limits: bool = True,
) -> np.ndarray:
    """Boolean mask of reachable rows of ``q[:, (z, alpha, beta)]``."""
    q = np.asarray(q, float).reshape(-1, 3)
    lim = kin.design.limits
    res = kin.ik_batch(q)
    lo, hi = lim.leg_range_m(stroke_m)
    ok = (res.status == Status.OK) & np.all((res.lengths >= lo) & (res.lengths <= hi), axis=1)
    if angle_limits:
        ok &= (np.abs(q[:, 1]) <= lim.roll_max_rad + 1e-12) & (np.abs(q[:, 2]) <= lim.pitch_max_rad + 1e-12)
    phi = kin.leg_angles(np.where(ok[:, None], res.pose, 0.0))
    ok &= np.all(np.abs(phi - 0.5 * math.pi) <= lim.leg_tilt_max_rad, axis=1)
    if lim.spherical_cone_max_rad is not None:
        g = kin.design.geometry
        R = rpy_to_matrix(res.pose[:, 3], res.pose[:, 4], res.pose[:, 5])
        n = R[..., :, 2]
        L = res.pose[:, None, :3] + np.einsum("nij,kj->nki", R, g.b_P) - g.a_B
        cosang = np.einsum("nki,ni->nk", L, n) / np.linalg.norm(L, axis=-1)
        ok &= np.all(cosang >= math.cos(lim.spherical_cone_max_rad), axis=1)
    return ok


def heave_range(
    kin: ExactKinematics, stroke_m: float | None = None, alpha: float = 0.0, beta: float = 0.0, *, tol: float = 1e-10
) -> tuple[float, float]:
    """``(z_min, z_max)`` [m] of the platform centre at a fixed attitude, by bisection."""
    z0 = kin.design.geometry.home_height_m
    if not reachable(kin, np.array([[z0, alpha, beta]]), stroke_m, angle_limits=False)[0]:
        raise UnreachablePoseError(f"attitude roll={alpha:.6g} rad, pitch={beta:.6g} rad is not reachable at home height")
    lo_b, hi_b = kin.design.limits.leg_range_m(stroke_m)

    def ok(z: float) -> bool:
        return bool(reachable(kin, np.array([[z, alpha, beta]]), stroke_m, angle_limits=False)[0])

    out = []
    for far in (max(1e-6, z0 - 2 * (hi_b - lo_b)), z0 + 2 * (hi_b - lo_b)):
        a, b = z0, far
        if ok(b):
            out.append(b)
            continue
        while abs(b - a) > tol:
            m = 0.5 * (a + b)
            a, b = (m, b) if ok(m) else (a, m)
        out.append(a)
    return out[0], out[1]


@dataclass(frozen=True)
class RangeRow:
    """Angular range at one height [rad]."""

    z_m: float
    roll_min: float  # at pitch 0
    roll_max: float
    pitch_min: float  # at roll 0
    pitch_max: float
    square_half_width: float  # largest s with every |alpha|, |beta| <= s reachable
    area_sr: float  # area of the reachable (alpha, beta) set [rad^2]


@dataclass(frozen=True)
class Workspace:
    """Reachable set on a (z, alpha, beta) grid."""

    design: str
    stroke_m: float
    angle_limits: bool
    z_m: np.ndarray
    alpha_rad: np.ndarray
    beta_rad: np.ndarray
    mask: np.ndarray  # (nz, na, nb)
    margin_m: np.ndarray | None = None  # (nz, na, nb) min stroke margin of the three legs [m]; < 0 outside

    @property
    def volume(self) -> float:
        """Reachable volume [m rad^2] (grid cell count x cell size)."""
        dz = np.diff(self.z_m).mean() if self.z_m.size > 1 else 1.0
        da = np.diff(self.alpha_rad).mean()
        db = np.diff(self.beta_rad).mean()
        return float(self.mask.sum() * dz * da * db)

    def ranges(self) -> list[RangeRow]:
        """The alpha-beta range at each height (Fig. 5.6)."""
        ia0 = int(np.argmin(np.abs(self.alpha_rad)))
        ib0 = int(np.argmin(np.abs(self.beta_rad)))
        da = np.diff(self.alpha_rad).mean()
        db = np.diff(self.beta_rad).mean()
        rows = []
        for k, z in enumerate(self.z_m):
            m = self.mask[k]
            ra = self.alpha_rad[m[:, ib0]]
            rb = self.beta_rad[m[ia0, :]]
            A, B = np.meshgrid(self.alpha_rad, self.beta_rad, indexing="ij")
            cheb = np.maximum(np.abs(A), np.abs(B))
            bad = cheb[~m]
            sq = float(bad.min()) - max(da, db) if bad.size else float(cheb.max())
            sq = max(sq, 0.0) if m[ia0, ib0] else 0.0
            rows.append(RangeRow(
                z_m=float(z),
                roll_min=float(ra.min()) if ra.size else math.nan,
                roll_max=float(ra.max()) if ra.size else math.nan,
                pitch_min=float(rb.min()) if rb.size else math.nan,
                pitch_max=float(rb.max()) if rb.size else math.nan,
                square_half_width=sq,
                area_sr=float(m.sum() * da * db),
            ))
        return rows


def workspace(
    kin: ExactKinematics,
    stroke_m: float | None = None,
    *,
    z_m: np.ndarray | None = None,
    alpha_rad: np.ndarray | None = None,
    beta_rad: np.ndarray | None = None,
    angle_limits: bool = True,
    n_z: int = 41,
    n_angle: int = 121,
) -> Workspace:
    """Reachable set on a grid. Defaults: the level heave range, +-(limit) or +-30 deg."""
    lim = kin.design.limits
    s = lim.usable_stroke_m if stroke_m is None else float(stroke_m)
    lim.leg_range_m(s)  # validates
    if n_z < 1 or n_angle < 3:
        raise ParameterError("n_z/n_angle", (n_z, n_angle), ">= 1 and >= 3")
    if z_m is None:
        zlo, zhi = heave_range(kin, s)
        z_m = np.linspace(zlo, zhi, n_z)
    amax = lim.roll_max_rad if angle_limits else math.radians(30.0)
    bmax = lim.pitch_max_rad if angle_limits else math.radians(30.0)
    alpha_rad = np.linspace(-amax, amax, n_angle) if alpha_rad is None else np.asarray(alpha_rad, float)
    beta_rad = np.linspace(-bmax, bmax, n_angle) if beta_rad is None else np.asarray(beta_rad, float)
    Z, A, B = np.meshgrid(z_m, alpha_rad, beta_rad, indexing="ij")
    q = np.column_stack([Z.ravel(), A.ravel(), B.ravel()])
    mask = reachable(kin, q, s, angle_limits=angle_limits).reshape(Z.shape)
    res = kin.ik_batch(q)
    lo, hi = lim.leg_range_m(s)
    margin = np.min(np.minimum(res.lengths - lo, hi - res.lengths), axis=1)
    margin[res.status != Status.OK] = np.nan
    return Workspace(kin.design.name, s, angle_limits, np.asarray(z_m), alpha_rad, beta_rad, mask,
                     margin.reshape(Z.shape))
