"""lfd.gaussians: densities, Karcher means and products of Gaussians, in R^n and on R^3 x S^3."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal

from lfd.frames import Frame, gaussian_to_world
from lfd.gaussians import (
    Gaussian,
    check_covariance,
    fit_gaussian,
    logpdf,
    product_of_gaussians,
    weighted_mean,
)
from lfd.manifolds import R3S3, Euclidean, Sphere3, quat_exp

SETTINGS = settings(max_examples=40, deadline=None)
seeds = st.integers(0, 2**31 - 1)


def random_spd(rng, d, scale=1.0):
    A = rng.normal(size=(d, d))
    return scale * (A @ A.T + 0.3 * np.eye(d))


def random_pose(rng, spread=1.0):
    q = quat_exp(rng.normal(size=3) * spread)
    return np.concatenate([rng.normal(size=3), q])


@SETTINGS
@given(seeds, st.integers(1, 4), st.integers(1, 3))
def test_logpdf_matches_scipy_in_rn(seed, d, K):
    rng = np.random.default_rng(seed)
    E = Euclidean(d)
    means = rng.normal(size=(K, d))
    covs = np.stack([random_spd(rng, d) for _ in range(K)])
    x = rng.normal(size=(7, d)) * 2
    out = logpdf(E, x, means, covs)
    assert out.shape == (7, K)
    for k in range(K):
        ref = multivariate_normal(means[k], covs[k]).logpdf(x)
        np.testing.assert_allclose(out[:, k], ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(logpdf(E, x, means[0], covs[0]), out[:, 0])


@SETTINGS
@given(seeds, st.integers(1, 4), st.integers(2, 4))
def test_product_of_gaussians_is_the_closed_form_in_rn(seed, d, P):
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(P, d))
    covs = np.stack([random_spd(rng, d) for _ in range(P)])
    mu, cov = product_of_gaussians(Euclidean(d), means, covs)
    # independent formula: fold pairwise, Sigma = S1 (S1 + S2)^-1 S2, mu = S2 (S1+S2)^-1 m1 + ...
    m, S = means[0], covs[0]
    for p in range(1, P):
        inv = np.linalg.inv(S + covs[p])
        m = covs[p] @ inv @ m + S @ inv @ means[p]
        S = S @ inv @ covs[p]
    np.testing.assert_allclose(mu, m, atol=1e-9)
    np.testing.assert_allclose(cov, S, atol=1e-9)
    # and the product density is the sum of log-densities up to a constant
    x = rng.normal(size=(5, d))
    diff = logpdf(Euclidean(d), x, mu, cov) - sum(
        logpdf(Euclidean(d), x, means[p], covs[p]) for p in range(P)
    )
    np.testing.assert_allclose(diff, diff[0], atol=1e-8)


def test_product_of_gaussians_is_batched():
    rng = np.random.default_rng(3)
    means = rng.normal(size=(4, 2, 3))
    covs = np.stack([[random_spd(rng, 3) for _ in range(2)] for _ in range(4)])
    mu, cov = product_of_gaussians(Euclidean(3), means, covs)
    assert mu.shape == (4, 3) and cov.shape == (4, 3, 3)
    for k in range(4):
        m1, c1 = product_of_gaussians(Euclidean(3), means[k], covs[k])
        np.testing.assert_allclose(mu[k], m1)
        np.testing.assert_allclose(cov[k], c1)


@SETTINGS
@given(seeds)
def test_product_on_r3s3_is_equivariant_under_a_change_of_world_frame(seed):
    rng = np.random.default_rng(seed)
    base = random_pose(rng, 0.5)
    means = np.stack([R3S3.exp(base, rng.normal(size=6) * 0.3) for _ in range(3)])
    covs = np.stack([random_spd(rng, 6, 0.05) for _ in range(3)])
    mu, cov = product_of_gaussians(R3S3, means, covs)
    frame = Frame.from_pose(random_pose(rng, 2.0))
    wm, wc = gaussian_to_world(R3S3, frame, means, covs)
    mu_w, cov_w = product_of_gaussians(R3S3, wm, wc)
    mu2, cov2 = gaussian_to_world(R3S3, frame, mu, cov)
    np.testing.assert_allclose(mu_w[:3], mu2[:3], atol=1e-8)
    assert np.linalg.norm(R3S3.log(mu_w, mu2)) < 1e-8
    np.testing.assert_allclose(cov_w, cov2, atol=1e-8)


@SETTINGS
@given(seeds)
@example(16565)  # factors far apart in rotation: 30 Gauss-Newton steps were not enough
def test_product_on_r3s3_is_stationary(seed):
    """At the product mean x: sum_p Lambda_p(transported) Log_x(mu_p) = 0 (Gauss-Newton optimum)."""
    rng = np.random.default_rng(seed)
    base = random_pose(rng, 1.0)
    means = np.stack([R3S3.exp(base, rng.normal(size=6) * 0.4) for _ in range(3)])
    covs = np.stack([random_spd(rng, 6, 0.1) for _ in range(3)])
    x, cov = product_of_gaussians(R3S3, means, covs)
    G = R3S3.transport_matrix(means, x[None])
    lam = G @ np.linalg.inv(covs) @ np.swapaxes(G, -1, -2)
    grad = np.einsum("pij,pj->i", lam, R3S3.log(x[None], means))
    assert np.abs(grad).max() < 1e-7
    np.testing.assert_allclose(np.linalg.inv(cov), lam.sum(0), rtol=1e-8, atol=1e-8)


def test_product_of_a_gaussian_with_itself_halves_the_covariance():
    rng = np.random.default_rng(0)
    m = random_pose(rng)
    c = random_spd(rng, 6, 0.1)
    mu, cov = product_of_gaussians(R3S3, np.stack([m, m]), np.stack([c, c]))
    assert np.linalg.norm(R3S3.log(m, mu)) < 1e-12
    np.testing.assert_allclose(cov, c / 2, atol=1e-12)


@SETTINGS
@given(seeds, st.integers(1, 5))
def test_karcher_mean_of_symmetric_points_is_the_centre(seed, n):
    rng = np.random.default_rng(seed)
    for man in (Sphere3(), R3S3):
        centre = man.exp(man.identity(), rng.normal(size=man.tdim))
        v = rng.normal(size=(n, man.tdim)) * 0.4
        pts = man.exp(centre[None], np.concatenate([v, -v]))
        start = man.exp(centre, rng.normal(size=man.tdim) * 0.2)
        mu = weighted_mean(man, pts, x0=start)
        assert np.linalg.norm(man.log(centre, mu)) < 1e-9


def test_weighted_mean_and_fit_in_rn_are_the_plain_formulas():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    w = rng.random(50)
    np.testing.assert_allclose(weighted_mean(Euclidean(3), x, w), w @ x / w.sum())
    mu, cov = fit_gaussian(Euclidean(3), x, reg=0.01)
    np.testing.assert_allclose(mu, x.mean(0))
    np.testing.assert_allclose(cov, np.cov(x.T, bias=True) + 0.01 * np.eye(3), atol=1e-12)
    with pytest.raises(ValueError, match="positive sum"):
        weighted_mean(Euclidean(3), x, np.zeros(50))


def test_gaussian_sample_fit_round_trip_on_r3s3():
    rng = np.random.default_rng(1)
    g = Gaussian(R3S3, random_pose(rng), np.diag([1e-4, 2e-4, 3e-4, 1e-2, 2e-2, 3e-2]))
    x = g.sample(20000, rng)
    h = Gaussian.fit(R3S3, x)
    assert np.linalg.norm(R3S3.log(g.mean, h.mean)) < 5e-3
    np.testing.assert_allclose(h.cov, g.cov, rtol=0.06, atol=6e-4)  # ~3.5 sigma of sampling
    assert np.isfinite(g.logpdf(x[0])) and g.logpdf(x[:3]).shape == (3,)


def test_check_covariance_errors():
    with pytest.raises(ValueError, match="square"):
        check_covariance(np.ones((2, 3)))
    with pytest.raises(ValueError, match="3x3"):
        check_covariance(np.eye(2), tdim=3)
    with pytest.raises(ValueError, match="NaN"):
        check_covariance(np.array([[1.0, np.nan], [np.nan, 1.0]]))
    with pytest.raises(ValueError, match="symmetric"):
        check_covariance(np.array([[1.0, 0.5], [0.0, 1.0]]))
    with pytest.raises(ValueError, match=r"matrix \(1,\).*positive definite"):
        check_covariance(np.stack([np.eye(2), np.diag([1.0, -1.0])]))
    np.testing.assert_array_equal(check_covariance(np.eye(3), 3), np.eye(3))
    with pytest.raises(ValueError, match="multiply"):
        Gaussian(R3S3, R3S3.identity(), np.eye(6)) * Gaussian(Euclidean(3), np.zeros(3), np.eye(3))
