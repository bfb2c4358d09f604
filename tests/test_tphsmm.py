"""lfd.tphsmm: the TP-HSMM of paper eq. 1, its EM, its HSMM part, its file format and its errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lfd.frames import Frame, global_gmm
from lfd.gaussians import logpdf
from lfd.io import FormatError, save_archive
from lfd.lqt import lqt, lqt_pose
from lfd.manifolds import R3S3, Euclidean, Product, Sphere3, quat_exp, rotvec_to_matrix
from lfd.reference import chain_posteriors_brute_force
from lfd.tphsmm import (
    TPHSMM,
    TPHSMM_KIND,
    TPHSMMWarning,
    _batch_log,
    _chain_forward_backward,
)
from lfd.viterbi import hsmm_viterbi

TOPOLOGIES = ["left-to-right", "mixture"]


# ---------------------------------------------------------------------------------------------
# ground truth: K components, each attached to one of P = 2 frames that move between demos
# ---------------------------------------------------------------------------------------------
def rot2(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


GT2 = {
    "own": [0, 0, 1, 1],  # the frame in which component k is tight
    "means": np.array([[0.0, 0.0], [1.0, 0.5], [-1.0, 0.6], [0.0, 0.0]]),
    "covs": np.array(
        [
            [[0.010, 0.004], [0.004, 0.005]],
            [[0.004, 0.000], [0.000, 0.012]],
            [[0.008, -0.003], [-0.003, 0.006]],
            [[0.003, 0.000], [0.000, 0.003]],
        ]
    ),
    "dur": 40,
}


def random_frames_2d(rng):
    return [
        Frame(rng.uniform(-3, 3, 2), rot2(rng.uniform(-np.pi, np.pi))),
        Frame(rng.uniform(4, 10, 2), rot2(rng.uniform(-np.pi, np.pi))),
    ]


def sample_2d(rng, M=5):
    data, frames, labels = [], [], []
    for _ in range(M):
        frs = random_frames_2d(rng)
        durs = np.maximum(rng.normal(GT2["dur"], 4, size=4).round().astype(int), 25)
        x, lab = [], []
        for k, d in enumerate(durs):
            local = rng.multivariate_normal(GT2["means"][k], GT2["covs"][k], size=d)
            fr = frs[GT2["own"][k]]
            x.append(local @ fr.A.T + fr.b)
            lab.append(np.full(d, k))
        data.append(np.concatenate(x))
        frames.append(frs)
        labels.append(np.concatenate(lab))
    return data, frames, labels


def random_pose(rng, pos=1.0, rot=np.pi):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return np.concatenate([rng.normal(size=3) * pos, quat_exp(axis * rng.uniform(0, rot))])


GT6 = {
    "own": [0, 0, 1, 1],
    "means": [
        np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
        np.concatenate([[0.1, 0.0, 0.05], quat_exp(np.array([0.0, 0.0, 0.8]))]),
        np.concatenate([[0.0, 0.0, 0.1], quat_exp(np.array([0.0, 0.6, 0.0]))]),
        np.concatenate([[0.0, 0.0, 0.0], quat_exp(np.array([0.3, 0.0, 0.0]))]),
    ],
    "std": np.array([4e-3, 4e-3, 4e-3, 0.04, 0.04, 0.04]),
    "dur": 40,
}


def sample_pose_demos(rng, M=4):
    data, frames, labels = [], [], []
    for _ in range(M):
        frs = [Frame.from_pose(random_pose(rng, 0.3)), Frame.from_pose(random_pose(rng, 0.3))]
        durs = np.maximum(rng.normal(GT6["dur"], 4, size=4).round().astype(int), 25)
        x, lab = [], []
        for k, d in enumerate(durs):
            v = rng.normal(size=(d, 6)) * GT6["std"]
            local = R3S3.exp(GT6["means"][k][None], v)
            fr = frs[GT6["own"][k]]
            x.append(R3S3.to_world(fr.b, fr.A, local))
            lab.append(np.full(d, k))
        data.append(np.concatenate(x))
        frames.append(frs)
        labels.append(np.concatenate(lab))
    return data, frames, labels


def smooth_pose_demos(rng, M=3, T=150, spread=0.3):
    """Continuous pose trajectories between two moving frames (no cluster structure)."""
    data, frames = [], []
    for _ in range(M):
        a, b = random_pose(rng, 0.1, spread), random_pose(rng, 0.1, spread)
        b[:3] += [0.4, 0.0, 0.2]
        s = np.linspace(0, 1, T)[:, None]
        x = R3S3.exp(a[None], s * R3S3.log(a, b)[None])
        x = R3S3.exp(x, rng.normal(size=(T, 6)) * np.r_[[2e-3] * 3, [1e-2] * 3])
        data.append(x)
        frames.append([Frame.from_pose(a), Frame.from_pose(b)])
    return data, frames


@pytest.fixture(scope="module")
def fitted_2d():
    rng = np.random.default_rng(7)
    data, frames, labels = sample_2d(rng)
    models = {t: TPHSMM(4, Euclidean(2), topology=t).fit(data, frames) for t in TOPOLOGIES}
    return models, data, frames, labels


@pytest.fixture(scope="module")
def fitted_pose():
    rng = np.random.default_rng(11)
    # 10 demonstrations: the frame a component does not follow must see it spread in all 6
    # tangent directions (with M <= 6 clusters its covariance would be rank-deficient, the
    # model overconfident in that frame, and the product pulled away from the owning frame)
    data, frames, labels = sample_pose_demos(rng, M=10)
    models = {t: TPHSMM(4, topology=t).fit(data, frames) for t in TOPOLOGIES}
    return models, data, frames, labels


# ---------------------------------------------------------------------------------------------
# kernels
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "manifold", [Euclidean(3), Sphere3(), R3S3, Product([Euclidean(2), Sphere3(), Euclidean(1)])]
)
def test_batch_log_equals_manifold_log(manifold):
    rng = np.random.default_rng(0)
    P, K, N = 2, 3, 40

    def points(shape):
        v = rng.normal(size=shape + (manifold.tdim,)) * 1.5
        return manifold.exp(np.broadcast_to(manifold.identity(), shape + (manifold.dim,)), v)

    mu, X = points((P, K)), points((P, N))
    X[0, :4] = mu[0, 0]  # zero-length logs
    if isinstance(manifold, Sphere3):
        X[1, 4] = -mu[1, 1]  # q and -q
    E = _batch_log(manifold, mu, np.ascontiguousarray(np.swapaxes(X, 1, 2))[:, None])
    ref = manifold.log(mu[:, :, None, :], X[:, None, :, :])
    np.testing.assert_allclose(np.swapaxes(E, -1, -2), ref, atol=1e-12)
    # per-component samples (the chain's windows): X of shape (P, K, dim, N)
    Xk = np.ascontiguousarray(
        np.broadcast_to(np.swapaxes(X, 1, 2)[:, None], (P, K, manifold.dim, N))
    )
    np.testing.assert_allclose(_batch_log(manifold, mu, Xk), E, atol=1e-15)


@pytest.mark.parametrize("D, T, K, seed", [(1, 8, 3, 0), (2, 9, 3, 1), (3, 10, 3, 2), (1, 7, 4, 3)])
def test_chain_forward_backward_matches_brute_force(D, T, K, seed):
    rng = np.random.default_rng(seed)
    logb = rng.normal(size=(T, K)) * 2
    stay = rng.uniform(0.1, 0.9, K)
    stay[-1] = 1.0
    with np.errstate(divide="ignore"):
        log_stay, log_adv = np.log(stay), np.log1p(-stay)
    post, logz, stays = _chain_forward_backward(logb, log_stay, log_adv, D)
    post_ref, logz_ref, stays_ref = chain_posteriors_brute_force(logb, log_stay, log_adv, D)
    np.testing.assert_allclose(logz, logz_ref, atol=1e-10)
    np.testing.assert_allclose(post, post_ref, atol=1e-12)
    np.testing.assert_allclose(stays[:-1], stays_ref[:-1], atol=1e-10)


def test_chain_forward_backward_long_sequences_are_finite():
    rng = np.random.default_rng(5)
    logb = rng.normal(size=(600, 24)) * 50 - 1e4  # large magnitudes, far-away components
    stay = np.full(24, 0.9)
    stay[-1] = 1.0
    with np.errstate(divide="ignore"):
        post, logz, _ = _chain_forward_backward(logb, np.log(stay), np.log1p(-stay), 12)
    assert np.isfinite(logz)
    np.testing.assert_allclose(post.sum(axis=1), 1.0, atol=1e-9)
    assert (post.sum(axis=0) >= 12 - 1e-9).all()  # every component: at least its minimum stay


# ---------------------------------------------------------------------------------------------
# EM
# ---------------------------------------------------------------------------------------------
def _assert_non_decreasing(history):
    h = np.asarray(history)
    assert len(h) >= 3
    assert (np.diff(h) >= -1e-9 * np.abs(h[:-1])).all(), np.diff(h).min()
    assert h[-1] > h[0]


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_em_is_monotone_in_rn(topology):
    rng = np.random.default_rng(1)
    data = [np.cumsum(rng.normal(size=(120, 3)), axis=0) for _ in range(3)]
    frames = [
        [Frame(rng.normal(size=3), rot2_3d(rng)), Frame(np.zeros(3), np.eye(3))] for _ in range(3)
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TPHSMMWarning)
        m = TPHSMM(6, Euclidean(3), topology=topology, max_iter=40, tol=0, reg=0.05).fit(
            data, frames
        )
    _assert_non_decreasing(m.log_likelihood_history)


def rot2_3d(rng):
    return rotvec_to_matrix(rng.normal(size=3))


@pytest.mark.parametrize("topology", TOPOLOGIES)
@pytest.mark.parametrize("spread", [0.3, 2.0])
def test_em_is_monotone_on_r3s3(topology, spread):
    rng = np.random.default_rng(2)
    data, frames = smooth_pose_demos(rng, spread=spread)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TPHSMMWarning)
        m = TPHSMM(8, topology=topology, max_iter=30, tol=0, reg=1e-4).fit(data, frames)
    _assert_non_decreasing(m.log_likelihood_history)
    assert len(m.log_likelihood_history) == m.n_iter + 1 == 31 and not m.converged


def test_covariances_are_the_map_estimate_at_convergence(fitted_2d):
    """Sigma = weighted scatter at the mean + N / (K N_k) reg (the documented regulariser)."""
    _, data, frames, _ = fitted_2d
    m = TPHSMM(4, Euclidean(2), topology="mixture", tol=1e-13, max_iter=500, reg=0.02)
    m.fit(data, frames)
    gamma = np.concatenate(m.responsibilities).T  # (K, N)
    Nk = gamma.sum(1)
    N, K = gamma.shape[1], 4
    for p in range(2):
        X = np.concatenate(
            [fr[p].A.T @ (x - fr[p].b).T for x, fr in zip(data, frames, strict=True)], axis=1
        )
        for k in range(K):
            w = gamma[k] / Nk[k]
            mu = X @ w
            np.testing.assert_allclose(m.local_means[p, k], mu, atol=1e-6)
            e = X - mu[:, None]
            cov = (e * w) @ e.T + N / (K * Nk[k]) * 0.02 * np.eye(2)
            np.testing.assert_allclose(m.local_covs[p, k], cov, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(m.priors, Nk / N, rtol=1e-6)


def test_mixture_responsibilities_are_eq1_posteriors(fitted_pose):
    """p_tk = pi_k prod_p N(xi^(p) | mu_k^(p), Sigma_k^(p)) / sum_h (...): log space, eq. 1."""
    models, data, frames, _ = fitted_pose
    m = models["mixture"]
    for x, frs, r in zip(data, frames, m.responsibilities, strict=True):
        log_joint = np.log(m.priors)[None] + sum(
            logpdf(R3S3, R3S3.to_local(fr.b, fr.A, x), m.local_means[p], m.local_covs[p])
            for p, fr in enumerate(frs)
        )
        ref = np.exp(log_joint - np.logaddexp.reduce(log_joint, axis=1, keepdims=True))
        np.testing.assert_allclose(r, ref, atol=1e-9)


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_responsibilities_sum_to_one(fitted_pose, topology):
    models, data, _, _ = fitted_pose
    m = models[topology]
    assert len(m.responsibilities) == len(data)
    for x, r in zip(data, m.responsibilities, strict=True):
        assert r.shape == (len(x), 4) and (r >= 0).all()
        np.testing.assert_allclose(r.sum(axis=1), 1.0, atol=1e-9)


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_recovers_ground_truth_2d(fitted_2d, topology):
    models, data, frames, labels = fitted_2d
    m = models[topology]
    assert m.converged and m.local_means.shape == (2, 4, 2) and m.local_covs.shape == (2, 4, 2, 2)
    for k, p in enumerate(GT2["own"]):
        n = sum((lab == k).sum() for lab in labels)
        se = np.sqrt(np.diag(GT2["covs"][k]) / n)
        assert (np.abs(m.local_means[p, k] - GT2["means"][k]) < 5 * se).all()
        np.testing.assert_allclose(
            m.local_covs[p, k], GT2["covs"][k], atol=0.25 * GT2["covs"][k].max()
        )
        other = m.local_covs[1 - p, k]  # the frame the component does not follow: broad
        assert np.linalg.eigvalsh(other).min() > 20 * np.linalg.eigvalsh(GT2["covs"][k]).max()
    # the segmentation: state sequences = the true labels (up to a step at each boundary)
    for s, lab in zip(m.state_sequences, labels, strict=True):
        assert (s == lab).mean() > 0.97
    # frames never seen: the global GMM follows each component's frame (the other is broad)
    new = random_frames_2d(np.random.default_rng(123))
    mu, cov = m.global_gmm(new)
    for k, p in enumerate(GT2["own"]):
        fr = new[p]
        true_mu, true_cov = fr.A @ GT2["means"][k] + fr.b, fr.A @ GT2["covs"][k] @ fr.A.T
        assert np.linalg.norm(mu[k] - true_mu) < 0.03
        np.testing.assert_allclose(cov[k], true_cov, atol=0.3 * true_cov.max())
    true_durs = np.array([[(lab == k).sum() for k in range(4)] for lab in labels])
    np.testing.assert_allclose(m.dur_mean, true_durs.mean(0), atol=1.5)
    np.testing.assert_allclose(m.dur_std, np.maximum(true_durs.std(0), 1.0), atol=1.5)


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_hsmm_part_is_left_to_right(fitted_2d, topology):
    m = fitted_2d[0][topology]
    A = np.exp(m.log_trans)
    np.testing.assert_allclose(A[[0, 1, 2], [1, 2, 3]], 1.0)
    assert np.isneginf(np.diag(m.log_trans)).all()
    assert np.isneginf(m.log_trans[3]).all()  # the last component is terminal
    np.testing.assert_allclose(np.exp(m.log_pi), [1, 0, 0, 0])
    assert m.visited.all() and m.log_pi.shape == (4,) and m.dur_mean.shape == (4,)


def test_transition_prior_makes_unseen_transitions_possible():
    rng = np.random.default_rng(7)
    data, frames, _ = sample_2d(rng, M=3)
    m = TPHSMM(4, Euclidean(2), trans_prior=0.1).fit(data, frames)
    A = np.exp(m.log_trans)
    np.testing.assert_allclose(A.sum(axis=1), 1.0)
    np.testing.assert_allclose(np.diag(A), 0.0)
    np.testing.assert_allclose(A[0], [0, 3.1 / 3.3, 0.1 / 3.3, 0.1 / 3.3])
    np.testing.assert_allclose(A[3], [1 / 3, 1 / 3, 1 / 3, 0])
    np.testing.assert_allclose(np.exp(m.log_pi), np.array([3.1, 0.1, 0.1, 0.1]) / 3.4)


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_recovers_ground_truth_on_r3s3_and_generalises_to_new_frames(fitted_pose, topology):
    models, data, frames, labels = fitted_pose
    m = models[topology]
    assert m.converged
    var = GT6["std"] ** 2
    for k, p in enumerate(GT6["own"]):
        err = R3S3.log(GT6["means"][k], m.local_means[p, k])
        assert np.abs(err[:3]).max() < 1.5e-3 and np.abs(err[3:]).max() < 0.015
        np.testing.assert_allclose(np.diag(m.local_covs[p, k]), var, rtol=0.3)
    for s, lab in zip(m.state_sequences, labels, strict=True):
        assert (s == lab).mean() > 0.97
    # unseen frames: the global GMM is the product over frames (Sec. V-B). The ground truth in
    # the frame a component follows is known; in the other frame there is none (the data are
    # spread by the moving frames), so the reference product takes the model's own Gaussian
    # there: global GMM == product(true owning Gaussian, learned other Gaussian), to within the
    # estimation error of the owning Gaussian.
    rng = np.random.default_rng(99)
    new = [Frame.from_pose(random_pose(rng, 0.3)), Frame.from_pose(random_pose(rng, 0.3))]
    mu, cov = m.global_gmm(new)
    assert mu.shape == (4, 7) and cov.shape == (4, 6, 6)
    ref_mu, ref_cov = global_gmm(R3S3, new, m.local_means, m.local_covs)
    np.testing.assert_array_equal(mu, ref_mu)
    np.testing.assert_array_equal(cov, ref_cov)
    for k, p in enumerate(GT6["own"]):
        true_means = m.local_means[:, k].copy()
        true_covs = m.local_covs[:, k].copy()
        true_means[p], true_covs[p] = GT6["means"][k], np.diag(var)
        gm, gc = global_gmm(R3S3, new, true_means[:, None], true_covs[:, None])
        err = R3S3.log(gm[0], mu[k])
        assert np.abs(err[:3]).max() < 1.5e-3 and np.abs(err[3:]).max() < 0.015
        # covariance: compare in the units of the reference (whitened), 1 = exact
        L = np.linalg.cholesky(gc[0])
        ev = np.linalg.eigvalsh(np.linalg.solve(L, np.linalg.solve(L, cov[k]).T))
        assert 0.6 < ev.min() and ev.max() < 1.4, ev
        # and it is close to the owning frame's Gaussian alone (the other frame is broad)
        fr = new[p]
        assert (
            np.linalg.norm(R3S3.log(R3S3.to_world(fr.b, fr.A, GT6["means"][k]), mu[k])[:3]) < 3e-3
        )


def test_left_to_right_state_sequences_are_monotone(fitted_pose):
    m = fitted_pose[0]["left-to-right"]
    for s in m.state_sequences:
        assert (np.diff(s) >= 0).all() and s[0] == 0 and s[-1] == 3


def test_left_to_right_keeps_components_shared_by_all_demos():
    """The reason for the default topology: the mixture EM lets components specialise."""
    rng = np.random.default_rng(3)
    data, frames = smooth_pose_demos(rng, M=3, T=200, spread=0.4)

    def worst_share(m):  # largest fraction of a component's weight taken from one demo
        mass = np.array([r.sum(0) for r in m.responsibilities])
        return (mass / mass.sum(0)).max()

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TPHSMMWarning)
        chain = TPHSMM(10).fit(data, frames)
        mix = TPHSMM(10, topology="mixture", max_iter=200, tol=1e-9).fit(data, frames)
    assert worst_share(chain) < 0.6
    assert worst_share(mix) > worst_share(chain)
    for r in chain.responsibilities:  # min_stay: >= floor(0.5 T / K) steps each
        assert (r.sum(0) >= 10 - 1e-9).all()


def test_unvisited_component_warns():
    # two constant poses, four components: in the mixture EM the twins are identical and the
    # argmax always picks the first of them
    x = np.concatenate([np.tile([0.0, 0.0], (40, 1)), np.tile([1.0, 0.0], (40, 1))])
    frames = [[Frame(np.zeros(2), np.eye(2))]] * 2
    with pytest.warns(TPHSMMWarning, match=r"component\(s\) \[1, 3\] of 4 are never"):
        m = TPHSMM(4, Euclidean(2), topology="mixture").fit([x, x], frames)
    assert m.visited.tolist() == [True, False, True, False]
    assert np.isneginf(m.log_pi[[1, 3]]).all() and np.isneginf(m.log_trans[:, [1, 3]]).all()
    assert np.isfinite(m.dur_mean).all() and (m.dur_std >= 1.0).all()


def test_no_convergence_warns():
    rng = np.random.default_rng(4)
    data, frames = smooth_pose_demos(rng)
    with pytest.warns(TPHSMMWarning, match="did not converge in 2 iterations"):
        m = TPHSMM(5, max_iter=2, tol=0).fit(data, frames)
    assert not m.converged and m.n_iter == 2


def test_per_dimension_regulariser_and_log_obs(fitted_pose):
    models, data, frames, _ = fitted_pose
    reg = [1e-6] * 3 + [1e-4] * 3
    m = TPHSMM(4, reg=reg).fit(data, frames)
    np.testing.assert_array_equal(m.reg, reg)
    mu, cov = m.global_gmm(frames[0])
    np.testing.assert_allclose(
        m.log_obs(data[0], mu, cov), logpdf(R3S3, data[0], mu, cov), rtol=1e-10, atol=1e-8
    )
    assert m.log_obs(data[0][0], mu, cov).shape == (1, 4)


# ---------------------------------------------------------------------------------------------
# save / load
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["2d-mixture", "pose-left-to-right"])
def test_save_load_round_trip_is_exact(tmp_path, fitted_2d, fitted_pose, which):
    m = fitted_2d[0]["mixture"] if which == "2d-mixture" else fitted_pose[0]["left-to-right"]
    frames = (fitted_2d if which == "2d-mixture" else fitted_pose)[2]
    path = tmp_path / "model.npz"
    m.save(path)
    m2 = TPHSMM.load(path)
    for name in [
        "priors",
        "local_means",
        "local_covs",
        "log_pi",
        "log_trans",
        "dur_mean",
        "dur_std",
        "reg",
        "log_likelihood_history",
        "visited",
    ]:
        np.testing.assert_array_equal(getattr(m2, name), getattr(m, name))
    for r, r2 in zip(m.responsibilities, m2.responsibilities, strict=True):
        np.testing.assert_array_equal(r, r2)
    for attr in [
        "n_components",
        "max_iter",
        "tol",
        "min_duration_std",
        "trans_prior",
        "karcher_iter",
        "topology",
        "min_stay",
        "n_iter",
        "converged",
    ]:
        assert getattr(m2, attr) == getattr(m, attr)
    assert m2.manifold == m.manifold and m2.n_frames == m.n_frames
    a, b = m.global_gmm(frames[0]), m2.global_gmm(frames[0])
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_load_refuses_other_kinds_versions_and_broken_archives(tmp_path, fitted_2d):
    m = fitted_2d[0]["mixture"]
    save_archive(tmp_path / "demo.npz", "lfd.demo", 1, {"t": np.zeros(3)}, {})
    with pytest.raises(FormatError, match="'lfd.demo' archive, not a 'lfd.tphsmm'"):
        TPHSMM.load(tmp_path / "demo.npz")
    m.save(tmp_path / "m.npz")
    from lfd.io import load_archive

    arrays, meta = load_archive(tmp_path / "m.npz", TPHSMM_KIND, [1])
    user = {
        k: v for k, v in meta.items() if k not in ("format", "version", "lfd_version", "created")
    }
    save_archive(tmp_path / "v2.npz", TPHSMM_KIND, 2, arrays, user)
    with pytest.raises(FormatError, match=r"newer lfd\?.*supports versions \[1\]"):
        TPHSMM.load(tmp_path / "v2.npz")
    broken = dict(arrays, log_trans=np.zeros((3, 3)))
    save_archive(tmp_path / "broken.npz", TPHSMM_KIND, 1, broken, user)
    with pytest.raises(FormatError, match="'log_trans' has shape"):
        TPHSMM.load(tmp_path / "broken.npz")
    missing = {k: v for k, v in arrays.items() if k != "dur_std"}
    save_archive(tmp_path / "missing.npz", TPHSMM_KIND, 1, missing, user)
    with pytest.raises(FormatError, match="inconsistent"):
        TPHSMM.load(tmp_path / "missing.npz")
    with pytest.raises(FileNotFoundError):
        TPHSMM.load(tmp_path / "nope.npz")
    with pytest.raises(RuntimeError, match="not fitted"):
        TPHSMM(3).save(tmp_path / "x.npz")


# ---------------------------------------------------------------------------------------------
# bad input: clear errors that name the problem and the demonstration
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pose_demos():
    rng = np.random.default_rng(0)
    data, frames, _ = sample_pose_demos(rng, M=2)
    return data, frames


def _fit_error(data, frames, K=4, manifold=R3S3, match=""):
    with pytest.raises(ValueError, match=match):
        TPHSMM(K, manifold).fit(data, frames)


def test_bad_shapes(pose_demos):
    data, frames = pose_demos
    _fit_error(
        [data[0], data[1][:, :6]],
        frames,
        match=r"demo 1: points of dimension 6 \(demo 0 "
        r"has dimension 7\), expected 7",
    )
    _fit_error([data[0][:, :6], data[1][:, :6]], frames, match="demo 0: points of dimension 6")
    _fit_error(
        [data[0], data[1][:, 0]], frames, match=r"demo 1: expected an array of shape \(T, 7\)"
    )
    _fit_error(data[0], frames, match="list of demonstrations")
    _fit_error([], [], match="no demonstrations")
    _fit_error([data[0], [["a"] * 7]], frames, match="demo 1: not a numeric array")


def test_nan_and_non_unit_quaternions_are_named(pose_demos):
    data, frames = pose_demos
    bad = data[1].copy()
    bad[17, 2] = np.nan
    _fit_error([data[0], bad], frames, match=r"demo 1: NaN or infinite value at index \(17,\)")
    bad = data[1].copy()
    bad[5, 3:] *= 1.01
    _fit_error(
        [data[0], bad],
        frames,
        match=r"demo 1 \(orientation part\): not a unit quaternion at index \(5,\)",
    )


def test_too_few_samples(pose_demos):
    data, frames = pose_demos
    _fit_error([data[0][:3], data[1][:3]], frames, K=8, match="6 samples for 8 components")
    _fit_error([data[0], data[1][:3]], frames, K=8, match="demo 1: 3 samples for 8 components")


def test_frame_errors(pose_demos):
    data, frames = pose_demos
    _fit_error(data, frames[:1], match="1 frame lists given for 2 demonstrations")
    _fit_error(
        data, [frames[0], frames[1][:1]], match="frames of demo 1: 1 frames given, expected 2"
    )
    _fit_error(data, [frames[0], [frames[1][0], "frame"]], match="demo 1, frame 1: expected an lfd")
    skew = Frame(np.zeros(3), np.diag([1.0, 2.0, 1.0]))
    _fit_error(
        data, [frames[0], [frames[1][0], skew]], match="demo 1, frame 1: A is not a rotation"
    )
    _fit_error(
        data,
        [frames[0], [frames[1][0], Frame(np.zeros(2), np.eye(2))]],
        match=r"demo 1, frame 1: A has shape \(2, 2\), expected \(3, 3\)",
    )
    _fit_error(data, [frames[0], frames[1][0]], match="expected a list of Frame")
    _fit_error(data, np.zeros((2, 2)), match="frames: expected a list")
    rng = np.random.default_rng(0)
    d2 = [rng.normal(size=(30, 2)) for _ in range(2)]
    _fit_error(
        d2,
        [[Frame(np.zeros(3), np.eye(3))]] * 2,
        manifold=Euclidean(2),
        match=r"demo 0, frame 0: A has shape \(3, 3\), expected \(2, 2\)",
    )


def test_model_usage_errors(fitted_pose):
    m = fitted_pose[0]["left-to-right"]
    frames = fitted_pose[2]
    with pytest.raises(ValueError, match="global_gmm: 1 frames given, expected 2"):
        m.global_gmm(frames[0][:1])
    with pytest.raises(RuntimeError, match="not fitted"):
        TPHSMM(3).global_gmm(frames[0])
    mu, cov = m.global_gmm(frames[0])
    with pytest.raises(ValueError, match="log_obs: expected means"):
        m.log_obs(fitted_pose[1][0], mu, cov[:2])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_components=0), "n_components"),
        (dict(n_components=2.5), "n_components"),
        (dict(reg=0.0), "reg must be positive"),
        (dict(reg=[1e-6] * 3), "reg: expected a scalar or 6 values"),
        (dict(max_iter=0), "max_iter"),
        (dict(tol=-1.0), "tol"),
        (dict(min_duration_std=0.0), "min_duration_std"),
        (dict(trans_prior=-1.0), "trans_prior"),
        (dict(karcher_iter=0), "karcher_iter"),
        (dict(topology="ergodic"), "topology"),
        (dict(min_stay=1.5), "min_stay"),
        (dict(manifold="R3S3"), "manifold"),
    ],
)
def test_bad_hyperparameters(kwargs, match):
    kwargs = {"n_components": 3, **kwargs}
    with pytest.raises(ValueError, match=match):
        TPHSMM(**kwargs)


# ---------------------------------------------------------------------------------------------
# the chain's E-step on the windows, and warm starts
# ---------------------------------------------------------------------------------------------
def test_chain_estep_on_windows_equals_per_demo_forward_backward():
    from lfd.tphsmm import _chain_estep

    rng = np.random.default_rng(5)
    K, lengths, dmins = 5, [40, 33, 51], [3, 2, 4]
    stay = rng.uniform(0.2, 0.9, K)
    stay[-1] = 1.0
    with np.errstate(divide="ignore"):
        log_stay, log_adv = np.log(stay), np.log1p(-stay)
    full = [rng.normal(size=(T, K)) * 3.0 for T in lengths]
    # windows: component k of demo m on steps k d .. T - (K - 1 - k) d - 1
    wins = [np.stack([f[k * d: k * d + T - (K - 1) * d, k] for k in range(K)])
            for f, T, d in zip(full, lengths, dmins, strict=True)]
    wb = np.concatenate([[0], np.cumsum([w.shape[1] for w in wins])])
    gw = np.empty((K, wb[-1]))
    ll, stays = _chain_estep(np.concatenate(wins, axis=1), wb, np.array(dmins), log_stay,
                             log_adv, gw)
    ll_ref, stays_ref = 0.0, np.zeros(K)
    for m, (f, T, d) in enumerate(zip(full, lengths, dmins, strict=True)):
        g, lz, st = _chain_forward_backward(f, log_stay, log_adv, d)
        ll_ref += lz
        stays_ref += st
        for k in range(K):
            np.testing.assert_allclose(gw[k, wb[m]:wb[m + 1]],
                                       g[k * d: k * d + T - (K - 1) * d, k], atol=1e-13)
            outside = np.r_[g[: k * d, k], g[k * d + T - (K - 1) * d:, k]]
            assert (outside == 0).all()  # no posterior mass where k cannot be
    assert ll == pytest.approx(ll_ref, rel=1e-13)
    np.testing.assert_allclose(stays, stays_ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_warm_start_reaches_the_cold_fit_on_perturbed_data(topology):
    """EM from a model fitted to nearby data (the situation of the skill's refits) reaches the
    same fixed point as a cold fit: means to 1e-6, log-likelihood to 1e-9 relative (both run
    to a tight tol), in fewer iterations."""
    rng = np.random.default_rng(3)
    data, frames, _ = sample_pose_demos(rng, M=6)
    moved = [R3S3.exp(x, rng.normal(size=(len(x), 6)) * np.r_[[2e-4] * 3, [2e-3] * 3])
             for x in data]
    opts = dict(topology=topology, tol=1e-12, max_iter=500)
    first = TPHSMM(4, **opts).fit(data, frames)
    cold = TPHSMM(4, **opts).fit(moved, frames)
    warm = TPHSMM(4, **opts).fit(moved, frames, init=first)
    assert warm.warm_started and not cold.warm_started
    assert warm.n_iter < cold.n_iter
    _assert_non_decreasing(warm.log_likelihood_history)
    ll_c, ll_w = cold.log_likelihood_history[-1], warm.log_likelihood_history[-1]
    assert abs(ll_w - ll_c) <= 1e-9 * abs(ll_c)
    for p in range(2):
        assert np.abs(R3S3.log(cold.local_means[p], warm.local_means[p])).max() < 1e-6
    np.testing.assert_allclose(warm.local_covs, cold.local_covs, rtol=1e-4, atol=1e-12)
    for a, b in zip(warm.state_sequences, cold.state_sequences, strict=True):
        np.testing.assert_array_equal(a, b)


def test_warm_start_from_its_own_fit_stops_at_once_and_survives_save_load(tmp_path,
                                                                          fitted_pose):
    model, data, frames = fitted_pose[0]["left-to-right"], fitted_pose[1], fitted_pose[2]
    assert model.stay.shape == (4,) and model.stay[-1] == 1.0
    path = tmp_path / "m.npz"
    model.save(path)
    loaded = TPHSMM.load(path)
    np.testing.assert_array_equal(loaded.stay, model.stay)
    again = TPHSMM(4).fit(data, frames, init=loaded)
    assert again.n_iter <= 2  # already at the fixed point (within tol)
    assert again.log_likelihood_history[-1] >= model.log_likelihood_history[-1] - 1e-6 * abs(
        model.log_likelihood_history[-1])
    # a mixture model (no stay probabilities): the chain starts from its durations
    mix = fitted_pose[0]["mixture"]
    assert mix.stay is None
    TPHSMM(4).fit(data, frames, init=mix)


def test_warm_start_errors(fitted_pose, fitted_2d):
    model, data, frames = fitted_pose[0]["left-to-right"], fitted_pose[1], fitted_pose[2]
    with pytest.raises(ValueError, match="expected a fitted TPHSMM"):
        TPHSMM(4).fit(data, frames, init="model")
    with pytest.raises(ValueError, match="not fitted"):
        TPHSMM(4).fit(data, frames, init=TPHSMM(4))
    with pytest.raises(ValueError, match="4 components, this one 3"):
        TPHSMM(3).fit(data, frames, init=model)
    with pytest.raises(ValueError, match="is on R\\^2"):
        TPHSMM(4).fit(data, frames, init=fitted_2d[0]["left-to-right"])
    with pytest.raises(ValueError, match="2 frames, the data 1"):
        TPHSMM(4).fit(data, [fr[:1] for fr in frames], init=model)


def test_forceful_skill_warm_start_option_uses_init_from_the_second_refit():
    """ForcefulSkill(warm_start=True) starts the refits after the first one warm (off by
    default, see lfd.skill.ForcefulSkill.fit for the measured reason)."""
    from lfd.demo import load_demos
    from lfd.eval.baselines import demo_root
    from lfd.skill import ForcefulSkill

    path = demo_root() / "pick_shaft"
    assert path.is_dir(), f"the shipped demonstrations are missing: {path} (nox -s data)"
    demos = load_demos(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cold = ForcefulSkill.for_skill("pick_shaft").fit(demos)
        warm = ForcefulSkill.for_skill("pick_shaft", warm_start=True).fit(demos)
        single = ForcefulSkill.for_skill("pick_shaft", warm_start=True,
                                         attractor_iterations=1).fit(demos)
    assert not cold.model.warm_started and warm.model.warm_started
    assert not single.model.warm_started  # the first refit always starts cold
    assert np.isfinite(warm.K).all() and warm.model.converged


# ---------------------------------------------------------------------------------------------
# The surface: from_params, reproduce, units (scale)
# ---------------------------------------------------------------------------------------------
def _params_of(m):
    trans = np.exp(m.log_trans)
    return dict(priors=m.priors, means=m.local_means, covs=m.local_covs, trans=trans,
                dur_mean=m.dur_mean, dur_std=m.dur_std, manifold=m.manifold,
                initial=np.exp(m.log_pi))  # fmt: skip


@pytest.mark.parametrize("which", ["2d", "pose"])
def test_from_params_rebuilds_a_fitted_model(tmp_path, fitted_2d, fitted_pose, which):
    fitted = fitted_2d if which == "2d" else fitted_pose
    m = fitted[0]["left-to-right"]
    frames = fitted[2][0]
    m2 = TPHSMM.from_params(**_params_of(m))
    assert m2.is_fitted and m2.n_frames == m.n_frames and m2.responsibilities == []
    np.testing.assert_array_equal(m2.log_trans, m.log_trans)
    np.testing.assert_array_equal(m2.log_pi, m.log_pi)
    for a, b in zip(m.global_gmm(frames), m2.global_gmm(frames), strict=True):
        np.testing.assert_array_equal(a, b)
    x0 = fitted[1][0][0]
    r1, r2 = m.reproduce(frames, x0, 60), m2.reproduce(frames, x0, 60)
    np.testing.assert_array_equal(r1.states, r2.states)
    np.testing.assert_array_equal(r1.pos, r2.pos)
    # it saves and loads (no demonstrations: no responsibilities) and warm-starts a fit
    m2.save(tmp_path / "m.npz")
    m3 = TPHSMM.load(tmp_path / "m.npz")
    assert m3.responsibilities == [] and m3.is_fitted
    np.testing.assert_array_equal(m3.local_covs, m.local_covs)
    data, frs = fitted[1], fitted[2]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TPHSMMWarning)
        w = TPHSMM(m.n_components, m.manifold).fit(data, frs, init=m2)
    assert w.warm_started and w.is_fitted


def test_from_params_default_initial_is_the_priors(fitted_2d):
    m = fitted_2d[0]["mixture"]
    p = _params_of(m)
    p.pop("initial")
    np.testing.assert_allclose(np.exp(TPHSMM.from_params(**p).log_pi), m.priors)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(priors=np.ones(3) / 3), r"means: expected shape \(2, 3, 2\)"),
        (dict(priors=np.full(4, 0.3)), "priors: must sum to 1"),
        (dict(priors=np.array([1.2, -0.2, 0, 0])), r"priors: probabilities must be in \[0, 1\]"),
        (dict(priors=np.ones((2, 2)) / 4), r"priors: expected shape \(K,\)"),
        (dict(means=np.zeros((2, 4, 3))), r"means: expected shape \(2, 4, 2\)"),
        (dict(means=np.full((2, 4, 2), np.nan)), "means: NaN or infinite"),
        (dict(covs=np.zeros((2, 4, 2, 2))), r"covs\[0, 0\] is not positive definite"),
        (dict(covs=np.tile([[1.0, 0.5], [0.0, 1.0]], (2, 4, 1, 1))), r"covs\[0, 0\] is not symm"),
        (dict(covs=np.zeros((2, 4, 3, 3))), r"covs: expected shape \(2, 4, 2, 2\)"),
        (dict(trans=np.full((4, 4), 2.0)), r"trans: probabilities must be in \[0, 1\]"),
        (dict(trans=np.zeros((3, 3))), r"trans: expected shape \(4, 4\)"),
        (dict(dur_mean=np.zeros(3)), r"dur_mean: expected shape \(4,\)"),
        (dict(dur_std=np.zeros(4)), "dur_std: must be > 0"),
        (dict(initial=np.zeros(4)), "initial: must sum to 1"),
        (dict(manifold="R^2"), "manifold must be an lfd.manifolds.Manifold"),
        (dict(reg=-1.0), "reg must be positive"),
    ],
)
def test_from_params_errors_name_the_field(fitted_2d, change, match):
    p = _params_of(fitted_2d[0]["left-to-right"])
    p.update(change)
    with pytest.raises(ValueError, match=match):
        TPHSMM.from_params(**p)


@pytest.mark.parametrize("which", ["2d", "pose"])
def test_reproduce_is_global_gmm_then_viterbi_then_lqt(fitted_2d, fitted_pose, which):
    """One call equals the pipeline of the primer (same numbers, bit for bit)."""
    fitted = fitted_2d if which == "2d" else fitted_pose
    m = fitted[0]["left-to-right"]
    frames = fitted[2][1]
    x0, goal = fitted[1][1][0], fitted[1][1][-1]
    T = len(fitted[1][1])
    rep = m.reproduce(frames, x0, T, final=goal)
    means, covs = m.global_gmm(frames)
    s = hsmm_viterbi(m.log_pi, m.log_trans, m.dur_mean, m.dur_std,
                     m.log_obs(x0[None], means, covs), T,
                     log_obs_final=m.log_obs(goal[None], means, covs)[0])  # fmt: skip
    prec = np.linalg.inv(covs)
    if which == "2d":
        ref = lqt(means[s], prec[s], 0.01, x0=x0)
        pos = ref.pos
    else:
        ref = lqt_pose(means[s], prec[s], 0.01, x0=x0)
        pos = ref.pose
    np.testing.assert_array_equal(rep.states, s)
    np.testing.assert_array_equal(rep.pos, pos)
    np.testing.assert_array_equal(rep.vel, ref.vel)
    np.testing.assert_array_equal(rep.acc, ref.acc)
    np.testing.assert_array_equal(rep.means, means)
    np.testing.assert_array_equal(rep.covs, covs)
    assert rep.segments[0][1] == 0 and sum(seg[2] for seg in rep.segments) == T
    assert rep.pos.shape == (T, m.manifold.dim) and rep.vel.shape == (T, m.manifold.tdim)


def test_reproduce_errors(fitted_2d):
    m = fitted_2d[0]["left-to-right"]
    frames = fitted_2d[2][0]
    x0 = fitted_2d[1][0][0]
    with pytest.raises(ValueError, match="T must be a positive integer"):
        m.reproduce(frames, x0, 0)
    with pytest.raises(ValueError, match=r"x0: expected one point of shape \(2,\)"):
        m.reproduce(frames, np.zeros((3, 2)), 10)
    with pytest.raises(ValueError, match=r"final: expected"):
        m.reproduce(frames, x0, 10, final=np.zeros(3))
    with pytest.raises(ValueError, match="needs T >= 2"):
        m.reproduce(frames, x0, 1, final=x0)
    with pytest.raises(ValueError, match="frames given, expected 2"):
        m.reproduce(frames[:1], x0, 10)
    with pytest.raises(RuntimeError, match="not fitted"):
        TPHSMM(3, Euclidean(2)).reproduce(frames, x0, 10)
    s3 = TPHSMM.from_params(np.ones(1), quat_exp(np.zeros((1, 1, 3))), np.eye(3)[None, None],
                            np.zeros((1, 1)), [5.0], [1.0], Sphere3())  # fmt: skip
    with pytest.raises(ValueError, match="the LQT needs R\\^n or R\\^3 x S\\^3"):
        s3.reproduce([Frame(np.zeros(4), np.eye(3))], np.array([1.0, 0, 0, 0]), 10)
    pose_mm = TPHSMM(2, scale=1000.0)
    assert pose_mm.reg[0] == pytest.approx(1.0) and pose_mm.reg[3] == 1e-6  # (1 mm)^2, rad^2


def test_same_data_in_millimetres_with_scale_1000_gives_the_same_model_and_reference(fitted_2d):
    """The defaults are in metres; `scale` converts them: the fit and the reference of data in mm
    are those of the data in m, times 1000 (up to rounding). EM runs a fixed number of
    iterations (tol=0): the log-likelihood differs by a constant, so a relative stopping test
    could stop one iteration apart."""
    _, data, frames, _ = fitted_2d
    data_mm = [x * 1000.0 for x in data]
    frames_mm = [[Frame(f.b * 1000.0, f.A) for f in frs] for frs in frames]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TPHSMMWarning)  # no convergence at tol = 0
        m = TPHSMM(4, Euclidean(2), tol=0.0, max_iter=15).fit(data, frames)
        mm = TPHSMM(4, Euclidean(2), tol=0.0, max_iter=15, scale=1000.0).fit(data_mm, frames_mm)
    np.testing.assert_allclose(mm.reg, m.reg * 1e6)
    np.testing.assert_allclose(mm.local_means, m.local_means * 1e3, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(mm.local_covs, m.local_covs * 1e6, rtol=1e-7, atol=1e-9)
    np.testing.assert_array_equal(mm.dur_mean, m.dur_mean)
    x0, goal = data[0][0], data[0][-1]
    rep = m.reproduce(frames[0], x0, 120, final=goal)
    rep_mm = mm.reproduce(frames_mm[0], x0 * 1000.0, 120, final=goal * 1000.0)
    np.testing.assert_array_equal(rep_mm.states, rep.states)
    np.testing.assert_allclose(rep_mm.pos, rep.pos * 1e3, rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(rep_mm.vel, rep.vel * 1e3, rtol=1e-6, atol=1e-5)


def test_scale_survives_save_load(tmp_path):
    rng = np.random.default_rng(3)
    data, frames, _ = sample_2d(rng)
    data_mm = [x * 1000.0 for x in data]
    frames_mm = [[Frame(f.b * 1000.0, f.A) for f in frs] for frs in frames]
    m = TPHSMM(4, Euclidean(2), scale=1000.0).fit(data_mm, frames_mm)
    m.save(tmp_path / "mm.npz")
    m2 = TPHSMM.load(tmp_path / "mm.npz")
    assert m2.scale == 1000.0
    np.testing.assert_array_equal(m2.reg, m.reg)
    x0 = data_mm[0][0]
    np.testing.assert_array_equal(m2.reproduce(frames_mm[0], x0, 50).pos,
                                  m.reproduce(frames_mm[0], x0, 50).pos)  # fmt: skip
    with pytest.raises(ValueError, match="scale must be positive"):
        TPHSMM(4, Euclidean(2), scale=0.0)
