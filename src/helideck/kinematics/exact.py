"""Exact kinematics of a 3-RPS mechanism with any revolute-axis layout.

"Exact" means the pose satisfies the mechanism's joint constraints: each
spherical-joint centre ``B_i`` stays in the plane of its leg (through ``A_i``,
normal to the revolute axis ``u_i``). The thesis's published IK (4.7) does not;
see :mod:`helideck.kinematics.thesis` and ``docs/kinematics.md``.

* **IK** ``(z, alpha, beta) -> (x, y, z, alpha, beta, gamma), l_i, phi_i`` in closed
  form (the parasitic motions x, y, gamma follow from the constraints).
* **FK** ``l_i -> pose, phi_i`` by damped Newton on the triangle-side equations
  (4.12) in the leg angles (the thesis's unknowns), with the closed-form
  3x3 solve of (4.18), and a continuation fallback that keeps the home
  assembly mode.

Pose vectors are ``[x, y, z, alpha, beta, gamma]`` of ``p_BP_B`` and
``R_BP = Rx(alpha) Ry(beta) Rz(gamma)``, metres and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike

from helideck.errors import (
    AngleLimitError,
    ConvergenceError,
    ParameterError,
    StrokeLimitError,
    UnreachablePoseError,
    check_finite,
)
from helideck.kinematics import _kernels as K
from helideck.params.records import Design

__all__ = [
    "Status",
    "STATUS_MESSAGES",
    "IKResult",
    "FKResult",
    "BatchIK",
    "BatchFK",
    "ExactKinematics",
    "WarmFK",
    "check_design",
]


class Status(IntEnum):
    """Outcome of one kinematic solve."""

    OK = K.OK
    STROKE = K.STROKE
    NO_ASSEMBLY = K.NO_ASSEMBLY
    NOT_CONVERGED = K.NOT_CONVERGED
    WRONG_MODE = K.WRONG_MODE
    NONFINITE = K.NONFINITE


STATUS_MESSAGES = {
    Status.OK: "solved",
    Status.STROKE: "a leg length is outside the actuator stroke",
    Status.NO_ASSEMBLY: "no assembly of the mechanism has these values",
    Status.NOT_CONVERGED: "the solver did not converge",
    Status.WRONG_MODE: "the only solution found is not the working assembly mode",
    Status.NONFINITE: "an input is NaN or infinite",
}


def _deg(x: float) -> str:
    return f"{x:.6g} rad ({math.degrees(x):.4g} deg)"


def _angle_error(name: str, value: float, limit: float) -> AngleLimitError:
    return AngleLimitError(name, value, f"within +-{limit:.6g} rad (+-{math.degrees(limit):.4g} deg)",
                           detail=f"{math.degrees(value):.4g} deg")


@dataclass(frozen=True)
class IKResult:
    """Exact IK of one pose.

    Attributes
    ----------
    pose : ndarray (6,)
        ``[x, y, z, alpha, beta, gamma]`` [m, rad].
    lengths : ndarray (3,)
        Leg lengths ``l_i`` [m].
    leg_angles : ndarray (3,)
        ``phi_i`` [rad], angle of leg i to its inward base direction (4.13).
    """

    pose: np.ndarray
    lengths: np.ndarray
    leg_angles: np.ndarray


@dataclass(frozen=True)
class FKResult:
    """Exact FK of one set of leg lengths."""

    pose: np.ndarray
    leg_angles: np.ndarray
    iterations: int
    residual: float  # max |f_k| of (4.12) [m^2]


@dataclass(frozen=True)
class BatchIK:
    pose: np.ndarray  # (N, 6)
    lengths: np.ndarray  # (N, 3)
    status: np.ndarray  # (N,) Status codes


@dataclass(frozen=True)
class BatchFK:
    pose: np.ndarray  # (N, 6)
    leg_angles: np.ndarray  # (N, 3)
    iterations: np.ndarray  # (N,)
    residual: np.ndarray  # (N,) [m^2]
    status: np.ndarray  # (N,)


class ExactKinematics:
    """Exact IK/FK of a :class:`~helideck.params.Design` (immutable model).

    Parameters
    ----------
    design : Design
        Geometry and limits. FK checks leg lengths against the physical stroke.
    tol : float, optional
        FK tolerance on the triangle-side residual, relative to ``H^2``.
    max_iter : int, optional
        Newton iterations per attempt.
    """

    def __init__(self, design: Design, *, tol: float = 4e-14, max_iter: int = 40) -> None:
        self.design = design
        g, lim = design.geometry, design.limits
        self._G = K.pack_geometry(g.a_B, g.b_P, g.u_B, lim.leg_min_m, lim.leg_max_m, g.home_height_m,
                                  lim.leg_tilt_max_rad)
        self._G.setflags(write=False)
        self.tol = float(tol) * g.base_radius_m**2
        self.max_iter = int(max_iter)
        self._phi_home = np.array(self._G[21])

    # ------------------------------------------------------------------ IK
    def ik(self, z: float, alpha: float, beta: float, *, check_limits: bool = True) -> IKResult:
        """Exact inverse kinematics of one pose.

        Parameters
        ----------
        z : float
            Height of the platform centre above the base plane [m].
        alpha, beta : float
            Roll about x and pitch about y [rad], order of (4.5).
        check_limits : bool
            Check the platform-angle limits and the physical stroke.

        Raises
        ------
        ParameterError
            NaN/inf or ``z <= 0``.
        AngleLimitError, StrokeLimitError, UnreachablePoseError
        """
        z = check_finite("z", z)
        alpha = check_finite("roll", alpha)
        beta = check_finite("pitch", beta)
        if z <= 0.0:
            raise ParameterError("z", z, "> 0 m (platform above the base plane)")
        lim = self.design.limits
        if check_limits:
            if abs(alpha) > lim.roll_max_rad:
                raise _angle_error("roll", alpha, lim.roll_max_rad)
            if abs(beta) > lim.pitch_max_rad:
                raise _angle_error("pitch", beta, lim.pitch_max_rad)
        pose = np.empty(6)
        lengths = np.empty(3)
        st = Status(K.ik_one(self._G, z, alpha, beta, pose, lengths))
        if st is not Status.OK:
            raise UnreachablePoseError(f"pose z={z:.6g} m, roll={_deg(alpha)}, pitch={_deg(beta)}: {STATUS_MESSAGES[st]}")
        if check_limits:
            self._check_stroke(lengths)
        phi = np.empty(3)
        K.leg_angles(self._G, pose, phi)
        return IKResult(pose=pose, lengths=lengths, leg_angles=phi)

    def ik_batch(self, q: ArrayLike) -> BatchIK:
        """IK over ``q[:, (z, alpha, beta)]``; no limit checks, status per row."""
        q = np.ascontiguousarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != 3:
            raise ParameterError("q.shape", q.shape, "(N, 3) rows of (z, alpha, beta)")
        n = q.shape[0]
        pose = np.empty((n, 6))
        lengths = np.empty((n, 3))
        status = np.empty(n, dtype=np.int8)
        K.ik_batch(self._G, q, pose, lengths, status)
        return BatchIK(pose=pose, lengths=lengths, status=status)

    def leg_angles(self, pose: ArrayLike) -> np.ndarray:
        """``phi_i`` [rad] of one pose (6,) or many (N, 6)."""
        p = np.ascontiguousarray(pose, dtype=float)
        out = np.empty(p.shape[:-1] + (3,))
        if p.ndim == 1:
            K.leg_angles(self._G, p, out)
        else:
            K.leg_angles_batch(self._G, p.reshape(-1, 6), out.reshape(-1, 3))
        return out

    def _check_stroke(self, lengths: np.ndarray) -> None:
        lo, hi = self.design.limits.leg_min_m, self.design.limits.leg_max_m
        for i, l in enumerate(lengths):
            if not (lo <= l <= hi):
                raise StrokeLimitError(f"l{i + 1}", float(l), f"within the stroke [{lo:.6g}, {hi:.6g}] m")

    def check_pose_limits(self, pose: np.ndarray) -> None:
        """Raise :class:`AngleLimitError` if roll/pitch exceed the software limits."""
        lim = self.design.limits
        if abs(pose[3]) > lim.roll_max_rad * (1 + 1e-12):
            raise _angle_error("roll", float(pose[3]), lim.roll_max_rad)
        if abs(pose[4]) > lim.pitch_max_rad * (1 + 1e-12):
            raise _angle_error("pitch", float(pose[4]), lim.pitch_max_rad)

    # ------------------------------------------------------------------ FK
    def fk(
        self, lengths: ArrayLike, *, guess: ArrayLike | None = None, check_limits: bool = True
    ) -> FKResult:
        """Exact forward kinematics of one set of leg lengths.

        Parameters
        ----------
        lengths : array_like (3,)
            ``l_1, l_2, l_3`` [m].
        guess : array_like (3,), optional
            Start for the leg angles ``phi`` [rad]; default the home pose (90 deg).
        check_limits : bool
            Check the physical stroke before solving and the platform-angle
            limits after.

        Raises
        ------
        ParameterError, StrokeLimitError, AngleLimitError
            Bad input or a pose beyond the limits.
        UnreachablePoseError
            No assembly in the working mode has these lengths.
        ConvergenceError
            Newton failed even by continuation from home.
        """
        l = np.asarray(lengths, dtype=float).reshape(-1)
        if l.shape != (3,):
            raise ParameterError("lengths", l.shape, "three leg lengths")
        for i, v in enumerate(l):
            check_finite(f"l{i + 1}", v)
        if check_limits:
            self._check_stroke(l)
        l = np.ascontiguousarray(l)
        phi = self._phi_home.copy() if guess is None else np.array(guess, dtype=float).reshape(3)
        pose = np.empty(6)
        info = np.empty(11)
        st = Status(K.fk_one(self._G, l, phi, pose, False, self.tol, self.max_iter, info))
        if st is Status.NOT_CONVERGED:
            raise ConvergenceError(
                f"FK of lengths {np.round(l, 6).tolist()} m did not converge "
                f"(residual {info[10]:.3g} m^2 after {int(info[9])} iterations)",
                iterations=int(info[9]), residual=float(info[10]),
            )
        if st is not Status.OK:
            raise UnreachablePoseError(f"lengths {np.round(l, 6).tolist()} m: {STATUS_MESSAGES[st]}")
        if check_limits:
            self.check_pose_limits(pose)
        return FKResult(pose=pose, leg_angles=phi, iterations=int(info[9]), residual=float(info[10]))

    def fk_batch(self, lengths: ArrayLike, *, check_stroke: bool = True) -> BatchFK:
        """FK over rows of ``lengths`` (N, 3), each from home; status per row, no raise."""
        l = np.ascontiguousarray(lengths, dtype=float)
        if l.ndim != 2 or l.shape[1] != 3:
            raise ParameterError("lengths.shape", l.shape, "(N, 3)")
        n = l.shape[0]
        pose = np.empty((n, 6))
        phi = np.empty((n, 3))
        info = np.empty((n, 2))
        status = np.empty(n, dtype=np.int8)
        K.fk_batch(self._G, l, self._phi_home, pose, phi, info, status, check_stroke, self.tol, self.max_iter)
        return BatchFK(pose=pose, leg_angles=phi, iterations=info[:, 0].astype(np.int32),
                       residual=info[:, 1], status=status)

    def warm_solver(self) -> "WarmFK":
        """A stateful FK solver warm-started from its previous solution."""
        return WarmFK(self)

    def home(self) -> IKResult:
        """The level pose at the design's home height."""
        return self.ik(self.design.geometry.home_height_m, 0.0, 0.0, check_limits=False)


class WarmFK:
    """FK for a stream of samples (a runtime loop): each solve starts from the last.

    ``solve`` returns the internal pose buffer ``[x, y, z, alpha, beta, gamma]``;
    copy it if you keep it. Leg lengths are checked against the physical stroke
    inside the kernel; angle limits are the caller's business. A failed solve
    raises a typed error and resets the warm start to home.
    """

    __slots__ = ("_kin", "_G", "_phi", "_pose", "_info", "_tol", "_max_iter")

    def __init__(self, kin: ExactKinematics) -> None:
        self._kin = kin
        self._G = kin._G
        self._phi = np.array(kin._G[21])
        self._pose = np.empty(6)
        self._info = np.empty(11)
        self._tol = kin.tol
        self._max_iter = kin.max_iter

    @property
    def leg_angles(self) -> np.ndarray:
        return self._phi

    def solve(self, lengths: np.ndarray) -> np.ndarray:
        """Solve for a contiguous float64 array of three lengths [m]."""
        st = K.fk_one(self._G, lengths, self._phi, self._pose, True, self._tol, self._max_iter, self._info)
        if st != 0:
            self._phi[:] = self._G[21]
            l = np.asarray(lengths, dtype=float)
            if st == K.NONFINITE:
                i = int(np.flatnonzero(~np.isfinite(l))[0])
                raise ParameterError(f"l{i + 1}", float(l[i]), "a finite number")
            if st == K.STROKE:
                self._kin._check_stroke(l)
            raise UnreachablePoseError(f"lengths {l.tolist()} m: {STATUS_MESSAGES[Status(st)]}")
        return self._pose


def check_design(design: Design) -> ExactKinematics:
    """Check that a design can stand at its home pose; return its kinematics.

    Raises
    ------
    ConfigError-like ParameterError naming the leg, its home length and the stroke.
    """
    kin = ExactKinematics(design)
    try:
        home = kin.home()
    except UnreachablePoseError as exc:
        raise ParameterError("home_height_m", design.geometry.home_height_m, "a height the mechanism can assemble at",
                             detail=str(exc)) from None
    lo, hi = design.limits.leg_min_m, design.limits.leg_max_m
    for i, l in enumerate(home.lengths):
        if not (lo - 1e-12 <= l <= hi + 1e-12):
            raise ParameterError(
                f"home leg length l{i + 1}", float(l), f"within the stroke [{lo:.6g}, {hi:.6g}] m",
                detail="home_height_m, radii and retracted_length_m are inconsistent",
            )
    return kin
