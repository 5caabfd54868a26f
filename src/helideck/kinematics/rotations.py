"""Rotation matrices in the thesis's order (eq. 4.5, 4.9).

``R = Rx(alpha) @ Ry(beta) @ Rz(gamma)``: rotate about the base x axis by
alpha (roll), then about the *new* y axis by beta (pitch), then about the
newest z axis by gamma (yaw) -- intrinsic x-y'-z''. All angles in radians,
right-hand rule. Every function broadcasts over leading array dimensions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["rotx", "roty", "rotz", "rpy_to_matrix", "matrix_to_rpy", "euler_rate_matrix"]


def _stack(rows: list[list[np.ndarray]]) -> np.ndarray:
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def rotx(a: ArrayLike) -> np.ndarray:
    """Rotation about x by ``a`` [rad]; shape ``(*a.shape, 3, 3)``."""
    a = np.asarray(a, dtype=float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return _stack([[o, z, z], [z, c, -s], [z, s, c]])


def roty(a: ArrayLike) -> np.ndarray:
    """Rotation about y by ``a`` [rad]."""
    a = np.asarray(a, dtype=float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return _stack([[c, z, s], [z, o, z], [-s, z, c]])


def rotz(a: ArrayLike) -> np.ndarray:
    """Rotation about z by ``a`` [rad]."""
    a = np.asarray(a, dtype=float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return _stack([[c, -s, z], [s, c, z], [z, z, o]])


def rpy_to_matrix(alpha: ArrayLike, beta: ArrayLike, gamma: ArrayLike = 0.0) -> np.ndarray:
    """``R = Rx(alpha) Ry(beta) Rz(gamma)``, eq. (4.9)."""
    alpha, beta, gamma = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (alpha, beta, gamma)))
    # the product written out (equal to rotx(a) @ roty(b) @ rotz(g), tests/test_rotations.py): one
    # allocation instead of three stacked matrices and two products; the runtime calls it on single rows
    ca, sa, cb, sb, cg, sg = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta), np.cos(gamma), np.sin(gamma)
    R = np.empty(alpha.shape + (3, 3))
    R[..., 0, 0] = cb * cg
    R[..., 0, 1] = -cb * sg
    R[..., 0, 2] = sb
    R[..., 1, 0] = ca * sg + sa * sb * cg
    R[..., 1, 1] = ca * cg - sa * sb * sg
    R[..., 1, 2] = -sa * cb
    R[..., 2, 0] = sa * sg - ca * sb * cg
    R[..., 2, 1] = sa * cg + ca * sb * sg
    R[..., 2, 2] = ca * cb
    return R


def matrix_to_rpy(R: ArrayLike) -> np.ndarray:
    """Inverse of :func:`rpy_to_matrix` for ``|beta| < pi/2``; returns ``[..., (alpha, beta, gamma)]``.

    From (4.9): ``R02 = sin b``, ``R12 = -cos b sin a``, ``R22 = cos b cos a``,
    ``R00 = cos g cos b``, ``R01 = -sin g cos b``.
    """
    R = np.asarray(R, dtype=float)
    alpha = np.arctan2(-R[..., 1, 2], R[..., 2, 2])
    beta = np.arctan2(R[..., 0, 2], np.hypot(R[..., 0, 0], R[..., 0, 1]))
    gamma = np.arctan2(-R[..., 0, 1], R[..., 0, 0])
    return np.stack([alpha, beta, gamma], axis=-1)


def euler_rate_matrix(alpha: ArrayLike, beta: ArrayLike) -> np.ndarray:
    """``E`` with ``omega_B = E @ [alpha_dot, beta_dot, gamma_dot]`` (omega in the base frame).

    Columns: ``e_x``, ``Rx(alpha) e_y``, ``Rx(alpha) Ry(beta) e_z``.
    """
    alpha, beta = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    o, z = np.ones_like(alpha), np.zeros_like(alpha)
    return _stack([[o, z, sb], [z, ca, -sa * cb], [z, sa, ca * cb]])
