"""The compiled product of Gaussians on R^3 x S^3 equals the generic manifold algorithm."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from lfd import gaussians as G
from lfd.manifolds import R3S3, Euclidean, Product, Sphere3


def _generic():
    m = Product([Euclidean(3), Sphere3()])
    m.name = "R^3 x S^3 (generic path)"  # a different name bypasses the compiled path
    return m


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), K=st.integers(1, 5), P=st.integers(1, 4),
       spread=st.floats(0.01, 1.2))  # fmt: skip
def test_compiled_product_matches_generic(seed, K, P, spread):
    rng = np.random.default_rng(seed)
    base = rng.normal(size=4)
    base /= np.linalg.norm(base)
    v = np.concatenate([rng.normal(size=(K, P, 3)), spread * rng.normal(size=(K, P, 3))], -1)
    means = R3S3.exp(np.concatenate([np.zeros(3), base]), v)
    B = rng.normal(size=(K, P, 6, 6))
    covs = B @ np.swapaxes(B, -1, -2) * 0.05 + 0.01 * np.eye(6)
    m1, c1 = G.product_of_gaussians(R3S3, means, covs)
    m2, c2 = G.product_of_gaussians(_generic(), means, covs)
    assert np.abs(R3S3.log(m1, m2)).max() < 1e-7
    np.testing.assert_allclose(c1, c2, atol=1e-9 * np.abs(c2).max())


def test_compiled_product_is_stationary():
    """At the product's mean the transported, precision-weighted offsets cancel."""
    rng = np.random.default_rng(3)
    q = rng.normal(size=(1, 3, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    means = np.concatenate([rng.normal(size=(1, 3, 3)), q], -1)
    covs = np.stack([np.stack([np.diag(rng.uniform(0.01, 0.5, 6)) for _ in range(3)])])
    mu, _ = G.product_of_gaussians(R3S3, means, covs)
    g = np.zeros(6)
    for p in range(3):
        Gm = R3S3.transport_matrix(means[0, p], mu[0])
        lam = Gm @ np.linalg.inv(covs[0, p]) @ Gm.T
        g += lam @ R3S3.log(mu[0], means[0, p])
    assert np.abs(g).max() < 1e-8
