"""Gaussians on manifolds (Zeestraten 2017), batched and in log space.

A Gaussian on a manifold ``M`` has a mean ``mu`` on ``M`` and a covariance ``Sigma`` in the tangent
space at ``mu``; its density at ``x`` is that of ``Log_mu(x)`` under ``N(0, Sigma)``::

    log N(x | mu, Sigma) = -1/2 (tdim log 2 pi + log det Sigma + e^T Sigma^-1 e),  e = Log_mu(x)

The mean of weighted samples is the weighted Karcher mean, found by iterating
``mu <- Exp_mu( sum_i w_i Log_mu(x_i) / sum_i w_i )``; the covariance is the weighted scatter of
``Log_mu(x_i)``. The product of Gaussians (used to fuse the frames of a task-parameterized
model, paper Sec. V-B "Initial Synthesis") is closed form in R^n and iterated on manifolds, with
each factor's covariance parallel-transported to the current estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from lfd._qkernels import qexp, qlog, qmul
from lfd.manifolds import R3S3, Euclidean, Manifold

__all__ = [
    "Gaussian",
    "check_covariance",
    "logpdf",
    "weighted_mean",
    "fit_gaussian",
    "product_of_gaussians",
    "LOG2PI",
]

LOG2PI = float(np.log(2.0 * np.pi))


def check_covariance(
    cov: np.ndarray, tdim: int | None = None, name: str = "covariance"
) -> np.ndarray:
    """Validate (batched) covariances: square, finite, symmetric and positive definite."""
    cov = np.asarray(cov, dtype=float)
    if cov.ndim < 2 or cov.shape[-1] != cov.shape[-2]:
        raise ValueError(f"{name}: expected square matrices (..., d, d), got shape {cov.shape}")
    if tdim is not None and cov.shape[-1] != tdim:
        raise ValueError(f"{name}: expected {tdim}x{tdim} matrices, got shape {cov.shape}")
    if not np.isfinite(cov).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(cov))[0])
        raise ValueError(f"{name}: NaN or infinite entry at index {idx}")
    asym = np.abs(cov - np.swapaxes(cov, -1, -2)).max(initial=0.0)
    scale = max(np.abs(cov).max(initial=0.0), 1e-300)
    if asym > 1e-8 * scale:
        raise ValueError(f"{name}: not symmetric (max |S - S^T| = {asym:.3g})")
    flat = cov.reshape((-1,) + cov.shape[-2:])
    for i, c in enumerate(flat):
        try:
            np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            ev = np.linalg.eigvalsh(0.5 * (c + c.T)).min()
            idx = tuple(int(j) for j in np.unravel_index(i, cov.shape[:-2]))  # not np.int64(..)
            where = f" (matrix {idx})" if cov.ndim > 2 else ""
            raise ValueError(
                f"{name}{where}: not positive definite (smallest eigenvalue {ev:.3g})"
            ) from None
    return cov


def logpdf(manifold: Manifold, x: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Log-densities of points ``x`` (N, dim) under K Gaussians ``mean`` (K, dim), ``cov``
    (K, d, d).

    Returns an array (N, K). A single Gaussian (``mean`` of shape (dim,)) gives shape (N,).
    """
    x = np.asarray(x, dtype=float)
    mean = np.asarray(mean, dtype=float)
    cov = np.asarray(cov, dtype=float)
    single = mean.ndim == 1
    if single:
        mean, cov = mean[None], cov[None]
    L = np.linalg.cholesky(cov)  # (K, d, d)
    logdet = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)  # (K,)
    e = manifold.log(mean[None, :, :], x[:, None, :])  # (N, K, d)
    # solve L z = e for each component
    z = np.linalg.solve(L[None], e[..., None])[..., 0]
    maha = np.einsum("nkd,nkd->nk", z, z)
    out = -0.5 * (manifold.tdim * LOG2PI + logdet[None, :] + maha)
    return out[:, 0] if single else out


def weighted_mean(
    manifold: Manifold,
    x: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    x0: np.ndarray | None = None,
    max_iter: int = 50,
    tol: float = 1e-12,
) -> np.ndarray:
    """Weighted Karcher mean of points ``x`` (N, dim) by iterated Log/Exp.

    Converges in one step in R^n. On S^3 it needs the points within a ball of radius ``pi/2``
    around the mean for uniqueness (always the case for the data of one Gaussian component).
    """
    x = np.asarray(x, dtype=float)
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=float)
    sw = w.sum()
    if not sw > 0:
        raise ValueError("weighted_mean: the weights must have a positive sum")
    w = w / sw
    mu = x[int(np.argmax(w))].copy() if x0 is None else np.asarray(x0, dtype=float).copy()
    if isinstance(manifold, Euclidean):
        return w @ x
    for _ in range(max_iter):
        delta = w @ manifold.log(mu[None], x)
        mu = manifold.exp(mu, delta)
        if np.linalg.norm(delta) < tol:
            break
    return mu


def fit_gaussian(
    manifold: Manifold,
    x: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    reg: float = 0.0,
    x0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and tangent-space covariance of ``x``; ``reg`` is added to the diagonal."""
    x = np.asarray(x, dtype=float)
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=float)
    mu = weighted_mean(manifold, x, w, x0=x0)
    e = manifold.log(mu[None], x)
    wn = w / w.sum()
    cov = (e * wn[:, None]).T @ e + reg * np.eye(manifold.tdim)
    return mu, 0.5 * (cov + cov.T)


def product_of_gaussians(
    manifold: Manifold,
    means: np.ndarray,
    covs: np.ndarray,
    *,
    max_iter: int = 100,
    tol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray]:
    """Product of P Gaussians, batched: ``means`` (..., P, dim), ``covs`` (..., P, d, d).

    ``max_iter`` is a safety bound, not a budget: the iteration stops at ``tol``, within a few
    steps when the factors are close; with the transported covariances the steps are not exact
    Newton steps, and for factors far apart in rotation convergence can be linear and slow.

    In R^n: ``Sigma = (sum_p Sigma_p^-1)^-1``, ``mu = Sigma sum_p Sigma_p^-1 mu_p`` (closed form).
    On a manifold the estimate ``x`` is refined by Gauss-Newton: each factor's covariance is
    transported from ``mu_p`` to ``x``, its mean seen as ``Log_x(mu_p)``, the Euclidean product
    is taken in ``T_x``, and ``x <- Exp_x(delta)`` until ``|delta| < tol``.
    Returns the mean (..., dim) and covariance (..., d, d) in the tangent space at the mean.
    """
    means = np.asarray(means, dtype=float)
    covs = np.asarray(covs, dtype=float)
    lam = np.linalg.inv(covs)
    if isinstance(manifold, Euclidean):
        Lam = lam.sum(-3)
        cov = np.linalg.inv(Lam)
        mu = np.einsum("...ij,...j->...i", cov, np.einsum("...pij,...pj->...i", lam, means))
        return mu, 0.5 * (cov + np.swapaxes(cov, -1, -2))
    if manifold == R3S3 and means.ndim == 3:
        mu, cov = _pog_r3s3(means, np.ascontiguousarray(lam), max_iter, tol)
        return mu, 0.5 * (cov + np.swapaxes(cov, -1, -2))
    # start from the most certain factor (largest precision trace)
    tr = np.trace(lam, axis1=-2, axis2=-1)  # (..., P)
    best = np.argmax(tr, axis=-1)
    x = np.take_along_axis(means, best[..., None, None], axis=-2)[..., 0, :]
    for _ in range(max_iter):
        G = manifold.transport_matrix(means, x[..., None, :])  # (..., P, d, d)
        lam_t = G @ lam @ np.swapaxes(G, -1, -2)
        e = manifold.log(x[..., None, :], means)  # (..., P, d)
        Lam = lam_t.sum(-3)
        rhs = np.einsum("...pij,...pj->...i", lam_t, e)
        delta = np.linalg.solve(Lam, rhs[..., None])[..., 0]
        x = manifold.exp(x, delta)
        if np.abs(delta).max(initial=0.0) < tol:
            break
    G = manifold.transport_matrix(means, x[..., None, :])
    Lam = (G @ lam @ np.swapaxes(G, -1, -2)).sum(-3)
    cov = np.linalg.inv(Lam)
    return x, 0.5 * (cov + np.swapaxes(cov, -1, -2))


# ---------------------------------------------------------------------------------------------
# Compiled product of Gaussians on R^3 x S^3 (same algorithm as the generic path, which the tests
# compare it with); it sits in the re-planning loop of Alg. 1, where frames may change every step.
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _qmul(a, b):  # pragma: no cover - compiled
    return np.array(qmul(a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]))


@numba.njit(cache=True)
def _qlog(q):  # pragma: no cover - compiled
    return np.array(qlog(q[0], q[1], q[2], q[3]))


@numba.njit(cache=True)
def _qexp(v):  # pragma: no cover - compiled
    return np.array(qexp(v[0], v[1], v[2]))


@numba.njit(cache=True)
def _rotm(v):  # pragma: no cover - compiled
    q = _qexp(v)
    w, x, y, z = q[0], q[1], q[2], q[3]
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


@numba.njit(cache=True)
def _transport_add(Lam, rhs, lp, R, e):  # pragma: no cover - compiled
    """Lam += G lp G^T and rhs += G lp G^T e, with G = blkdiag(I, R) (no allocation)."""
    lt = np.empty((6, 6))
    for i in range(6):
        for j in range(6):
            v = 0.0
            if i < 3 and j < 3:
                v = lp[i, j]
            elif i < 3:
                for b in range(3):
                    v += lp[i, 3 + b] * R[j - 3, b]
            elif j < 3:
                for a in range(3):
                    v += R[i - 3, a] * lp[3 + a, j]
            else:
                for a in range(3):
                    ra = R[i - 3, a]
                    for b in range(3):
                        v += ra * lp[3 + a, 3 + b] * R[j - 3, b]
            lt[i, j] = v
    for i in range(6):
        acc = 0.0
        for j in range(6):
            Lam[i, j] += lt[i, j]
            acc += lt[i, j] * e[j]
        rhs[i] += acc


@numba.njit(cache=True)
def _pog_r3s3(means, lam, max_iter, tol):  # pragma: no cover - compiled
    K, P = means.shape[0], means.shape[1]
    mu = np.empty((K, 7))
    cov = np.empty((K, 6, 6))
    Lam = np.zeros((6, 6))
    rhs = np.zeros(6)
    e = np.zeros(6)
    for k in range(K):
        best, bt = 0, -1.0
        for p in range(P):
            t = 0.0
            for i in range(6):
                t += lam[k, p, i, i]
            if t > bt:
                bt, best = t, p
        x = means[k, best].copy()
        for it in range(max_iter + 1):
            Lam[:] = 0.0
            rhs[:] = 0.0
            xinv = np.array([x[3], -x[4], -x[5], -x[6]])
            for p in range(P):
                for i in range(3):
                    e[i] = means[k, p, i] - x[i]
                e[3:] = _qlog(_qmul(means[k, p, 3:], xinv))
                R = _rotm(-0.5 * e[3:])  # parallel transport T_mu_p -> T_x
                _transport_add(Lam, rhs, lam[k, p], R, e)
            if it == max_iter:
                break
            delta = np.linalg.solve(Lam, rhs)
            for i in range(3):
                x[i] += delta[i]
            x[3:] = _qmul(_qexp(delta[3:]), x[3:])
            if np.abs(delta).max() < tol:
                Lam[:] = 0.0
                xinv = np.array([x[3], -x[4], -x[5], -x[6]])
                for p in range(P):
                    e[3:] = _qlog(_qmul(means[k, p, 3:], xinv))
                    _transport_add(Lam, rhs, lam[k, p], _rotm(-0.5 * e[3:]), e)
                break
        mu[k] = x
        cov[k] = np.linalg.inv(Lam)
    return mu, cov


@dataclass
class Gaussian:
    """A Gaussian on ``manifold``: mean on the manifold, covariance in ``T_mean``."""

    manifold: Manifold
    mean: np.ndarray
    cov: np.ndarray

    def __post_init__(self):
        self.mean = self.manifold.check(np.asarray(self.mean, dtype=float), "Gaussian mean")
        if self.mean.ndim != 1:
            raise ValueError(f"Gaussian mean: expected one point of shape ({self.manifold.dim},)")
        self.cov = check_covariance(self.cov, self.manifold.tdim, "Gaussian covariance")

    def logpdf(self, x: np.ndarray) -> np.ndarray:
        """Log-density at points ``x`` (N, dim) -> (N,); a single point gives a scalar."""
        x = self.manifold.check(x, "x")
        single = x.ndim == 1
        out = logpdf(self.manifold, np.atleast_2d(x), self.mean, self.cov)
        return out[0] if single else out

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` points: ``Exp_mu(v)``, ``v ~ N(0, Sigma)`` in the tangent space."""
        v = rng.multivariate_normal(np.zeros(self.manifold.tdim), self.cov, size=n)
        return self.manifold.exp(self.mean[None], v)

    @classmethod
    def fit(cls, manifold: Manifold, x: np.ndarray, weights=None, reg: float = 0.0) -> Gaussian:
        x = manifold.check(x, "x")
        if len(x) < 1:
            raise ValueError("Gaussian.fit needs at least one sample")
        mu, cov = fit_gaussian(manifold, x, weights, reg=reg)
        return cls(manifold, mu, cov)

    def __mul__(self, other: Gaussian) -> Gaussian:
        if other.manifold != self.manifold:
            raise ValueError(f"cannot multiply Gaussians on {self.manifold} and {other.manifold}")
        mu, cov = product_of_gaussians(
            self.manifold, np.stack([self.mean, other.mean]), np.stack([self.cov, other.cov])
        )
        return Gaussian(self.manifold, mu, cov)
