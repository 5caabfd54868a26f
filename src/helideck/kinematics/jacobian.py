"""Velocity kinematics and the wrench system of the exact 3-RPS model.

For a pose ``X = [x, y, z, alpha, beta, gamma]`` (vectorised over leading
dimensions), with ``r_i = R b_i`` (B frame), leg unit vectors ``s_i`` and
revolute axes ``u_i``:

* leg rates ``l_i' = s_i . v + (r_i x s_i) . omega`` (actuation wrenches);
* constraints ``u_i . v + (r_i x u_i) . omega = 0`` (each RPS leg transmits a
  force through ``B_i`` along ``u_i``: the constraint wrenches);
* ``v = p'``, ``omega = E(alpha, beta) [alpha', beta', gamma']``.

The 6x6 matrix ``W`` whose rows are those six unit wrenches (force, moment
about the platform centre) maps the twist to ``[l', 0]``. Splitting
``X`` into the independent ``q = (z, alpha, beta)`` and the parasitic
``d = (x, y, gamma)`` gives

``d' = D q'`` and ``l' = J_inv q'``, ``J_inv = K_aq + K_ad D``, ``D = -K_cd^{-1} K_cq``,

with ``K = W T`` and ``T = blockdiag(I, E)``. ``J = J_inv^{-1}`` is the direct
Jacobian ``q' = J l'``. Statics follow by virtual work (``F = -J_inv^{-T} Q``)
or directly from ``W^T [F; lambda] = -w_ext``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from helideck.kinematics.rotations import euler_rate_matrix, rpy_to_matrix
from helideck.params.records import Geometry

__all__ = ["LegState", "leg_state", "wrench_matrix", "Jacobians", "jacobians", "IDX_Q", "IDX_D"]

IDX_Q = (2, 3, 4)  # z, alpha, beta
IDX_D = (0, 1, 5)  # x, y, gamma


@dataclass(frozen=True)
class LegState:
    """Per-leg vectors at a pose (all in B); leading dims ``(...)``."""

    R: np.ndarray  # (..., 3, 3)
    r: np.ndarray  # (..., 3, 3) r_i = R b_i, row i
    L: np.ndarray  # (..., 3, 3) leg vectors B_i - A_i
    lengths: np.ndarray  # (..., 3)
    s: np.ndarray  # (..., 3, 3) unit leg vectors


def leg_state(geometry: Geometry, pose: ArrayLike) -> LegState:
    """Leg vectors of a pose ``[x, y, z, alpha, beta, gamma]`` (..., 6)."""
    X = np.asarray(pose, dtype=float)
    R = rpy_to_matrix(X[..., 3], X[..., 4], X[..., 5])
    r = np.einsum("...ij,kj->...ki", R, geometry.b_P)
    L = X[..., None, 0:3] + r - geometry.a_B
    lengths = np.linalg.norm(L, axis=-1)
    s = L / lengths[..., None]
    return LegState(R=R, r=r, L=L, lengths=lengths, s=s)


def wrench_matrix(geometry: Geometry, pose: ArrayLike, *, length_scale: float | None = None) -> np.ndarray:
    """The 6x6 unit-wrench matrix ``W`` (rows: 3 actuation, 3 constraint).

    Each row is ``[f, m]`` with ``m = r_i x f`` about the platform centre.
    With ``length_scale`` the moment columns are divided by it, making ``W``
    dimensionless for condition numbers (default: none).
    """
    st = leg_state(geometry, pose)
    u = np.broadcast_to(geometry.u_B, st.s.shape)
    top = np.concatenate([st.s, np.cross(st.r, st.s)], axis=-1)
    bot = np.concatenate([u, np.cross(st.r, u)], axis=-1)
    W = np.concatenate([top, bot], axis=-2)
    if length_scale is not None:
        W = W.copy()
        W[..., 3:] /= float(length_scale)
    return W


@dataclass(frozen=True)
class Jacobians:
    """Velocity maps at a pose (leading dims ``(...)``).

    Attributes
    ----------
    J_inv : (..., 3, 3)
        ``l' = J_inv [z', alpha', beta']`` [m/m, m/rad].
    D : (..., 3, 3)
        ``[x', y', gamma'] = D [z', alpha', beta']`` (parasitic rates).
    W : (..., 6, 6)
        Unit-wrench matrix (see :func:`wrench_matrix`).
    T : (..., 6, 6)
        ``twist = T X'``.
    K_cd : (..., 3, 3)
        Constraint block on the parasitic coordinates; singular at a
        constraint singularity.
    """

    J_inv: np.ndarray
    D: np.ndarray
    W: np.ndarray
    T: np.ndarray
    K_cd: np.ndarray

    @property
    def J(self) -> np.ndarray:
        """Direct Jacobian ``q' = J l'``."""
        return np.linalg.inv(self.J_inv)

    @property
    def S_q(self) -> np.ndarray:
        """``X' = S_q q'`` (6x3), the full pose rate from the independent rates."""
        shape = self.D.shape[:-2]
        S = np.zeros(shape + (6, 3))
        S[..., list(IDX_Q), [0, 1, 2]] = 1.0
        S[..., list(IDX_D), :] = self.D
        return S


def jacobians(geometry: Geometry, pose: ArrayLike) -> Jacobians:
    """Exact velocity Jacobians at a pose (must satisfy the constraints)."""
    X = np.asarray(pose, dtype=float)
    W = wrench_matrix(geometry, X)
    E = euler_rate_matrix(X[..., 3], X[..., 4])
    T = np.zeros(X.shape[:-1] + (6, 6))
    T[..., 0, 0] = T[..., 1, 1] = T[..., 2, 2] = 1.0
    T[..., 3:, 3:] = E
    Kmat = W @ T
    q, d = list(IDX_Q), list(IDX_D)
    K_aq, K_ad = Kmat[..., :3, :][..., :, q], Kmat[..., :3, :][..., :, d]
    K_cq, K_cd = Kmat[..., 3:, :][..., :, q], Kmat[..., 3:, :][..., :, d]
    D = -np.linalg.solve(K_cd, K_cq)
    J_inv = K_aq + K_ad @ D
    return Jacobians(J_inv=J_inv, D=D, W=W, T=T, K_cd=K_cd)
