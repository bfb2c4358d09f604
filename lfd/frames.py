"""Task frames (task parameters) ``(b, A)`` and the transforms of data and Gaussians through them.

Paper Sec. III-A: frame ``p`` is the translation ``b`` and rotation ``A`` of a coordinate system
in the world; a demonstration seen from it is ``xi^(p) = A^-1 (xi - b)``. On R^3 x S^3 this means
position ``R^T (p - b)`` and orientation ``q_A^-1 * q``. A Gaussian ``(mu, Sigma)`` given in the
frame maps to the world as ``(A mu + b, M Sigma M^T)`` with ``M`` = :meth:`Manifold.frame_tangent`
(``blkdiag(R, R)`` for poses, since tangents are world-frame rotation vectors).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lfd.gaussians import product_of_gaussians
from lfd.manifolds import R3S3, Manifold

__all__ = ["Frame", "to_local", "to_world", "gaussian_to_world", "global_gmm"]


@dataclass(frozen=True)
class Frame:
    """A task frame: origin ``b`` and linear part ``A`` (a rotation for rigid frames).

    For R^3 x S^3 build it with :meth:`from_pose`; for R^n teaching examples any invertible
    ``A`` (n x n) and ``b`` (n,) work.
    """

    b: np.ndarray
    A: np.ndarray

    def __post_init__(self):
        b = np.asarray(self.b, dtype=float)
        A = np.asarray(self.A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"Frame: A must be a square matrix, got shape {A.shape}")
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            raise ValueError("Frame: b and A must be finite")
        if abs(np.linalg.det(A)) < 1e-12:
            raise ValueError("Frame: A is singular")
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "A", A)

    @classmethod
    def from_pose(cls, pose: np.ndarray, manifold: Manifold = R3S3) -> Frame:
        """The frame of a rigid pose ``[x, y, z, qw, qx, qy, qz]`` on ``manifold``."""
        pose = R3S3.check(np.asarray(pose, dtype=float), "frame pose")
        b, A = manifold.frame_from_pose(pose)
        return cls(b, A)

    @classmethod
    def identity(cls, manifold: Manifold = R3S3) -> Frame:
        """The world frame itself, in the form ``manifold`` expects."""
        try:
            return cls.from_pose(R3S3.identity(), manifold)
        except ValueError:  # manifolds without a pose frame (R^n teaching examples)
            return cls(np.zeros(manifold.dim), np.eye(manifold.dim))


def to_local(manifold: Manifold, frame: Frame, x: np.ndarray) -> np.ndarray:
    """World points (..., dim) seen from ``frame``: ``A^-1 (x - b)``."""
    return manifold.to_local(frame.b, frame.A, x)


def to_world(manifold: Manifold, frame: Frame, x: np.ndarray) -> np.ndarray:
    """Local points of ``frame`` (..., dim) in the world: ``A x + b``."""
    return manifold.to_world(frame.b, frame.A, x)


def gaussian_to_world(
    manifold: Manifold, frame: Frame, mean: np.ndarray, cov: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Map Gaussians (..., dim), (..., d, d) given in ``frame`` to the world frame."""
    M = manifold.frame_tangent(frame.A)
    return to_world(manifold, frame, mean), M @ np.asarray(cov, dtype=float) @ M.T


def global_gmm(
    manifold: Manifold,
    frames: Sequence[Frame],
    local_means: np.ndarray,
    local_covs: np.ndarray,
    **kwargs,
) -> tuple[np.ndarray, np.ndarray]:
    """Global Gaussians of a TP-GMM for the given frames (product over frames).

    ``local_means`` (P, K, dim) and ``local_covs`` (P, K, d, d) are the per-frame components;
    returns means (K, dim) and covariances (K, d, d) in the world frame.
    """
    local_means = np.asarray(local_means, dtype=float)
    local_covs = np.asarray(local_covs, dtype=float)
    P = local_means.shape[0]
    if len(frames) != P:
        raise ValueError(f"global_gmm: {len(frames)} frames given for a model with {P} frames")
    wm, wc = [], []
    for p, fr in enumerate(frames):
        m, c = gaussian_to_world(manifold, fr, local_means[p], local_covs[p])
        wm.append(m)
        wc.append(c)
    means = np.stack(wm, axis=1)  # (K, P, dim)
    covs = np.stack(wc, axis=1)  # (K, P, d, d)
    return product_of_gaussians(manifold, means, covs, **kwargs)
