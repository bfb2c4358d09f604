"""Tests of the stiffness optimisation, paper eqs. 6-7 (``lfd.stiffness``).

The key test generates data from the attractor model's own assumption (see the book's
Implementation notes): a virtual unit-mass / unit-inertia mass-spring-damper ``xdd = K_k
Log_x(y_k) - K_d xd + f`` pulled towards per-component attractor poses ``y_k`` with known,
anisotropic, non-diagonal stiffness ``K_k``, pushed by contact-like wrenches, integrated on
R^3 x S^3 with the Exp map, in several demonstrations whose frames differ. The optimiser has
to give the stiffness back.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import expit

from lfd.attractor import control_input, simulate_virtual_system
from lfd.frames import Frame, to_world
from lfd.manifolds import R3S3, Euclidean, quat_exp, rotvec_to_matrix
from lfd.stiffness import (
    StiffnessBounds,
    StiffnessError,
    StiffnessPrior,
    StiffnessResult,
    optimize_stiffness,
    sufficient_statistics,
)

DT = 1e-3  # s: data at 1 kHz
SEG = 1500  # samples per component (1.5 s)
REST = 150  # samples without contact at both ends of a segment
N_PUSH = 4  # pushes per segment, each along a different direction
K_TRANS = (200.0, 2500.0)  # N/m, range of the true translational eigenvalues
K_ROT = (80.0, 290.0)  # Nm/rad, range of the true rotational eigenvalues
AMP = (25.0, 8.0)  # N, Nm: push magnitudes
STEP = (0.003, 0.01)  # m, rad: offsets between consecutive attractors


# --- data from the model's own assumption ------------------------------------------------------
def true_block(rng, lo, hi):
    """Anisotropic, non-diagonal SPD 3x3 block with eigenvalues spread over [lo, hi]."""
    ev = np.array([1.05 * lo, 0.95 * hi, np.exp(rng.uniform(np.log(lo), np.log(hi)))])
    R = rotvec_to_matrix(rng.normal(size=3))
    return R @ np.diag(rng.permutation(ev)) @ R.T


def contact_wrench(rng, n_comp):
    """Contact-like wrench: in each segment N_PUSH smooth pushes (sin^2 pulses), force and torque
    each along +- the axes of a random basis, no contact at the segment ends."""
    T = n_comp * SEG
    f = np.zeros((T, 6))
    L = (SEG - 2 * REST) // N_PUSH
    pulse = np.sin(np.pi * np.arange(L) / L) ** 2
    for start in range(0, T, SEG):
        for part, amp in ((slice(0, 3), AMP[0]), (slice(3, 6), AMP[1])):
            R = rotvec_to_matrix(rng.normal(size=3))
            dirs = np.concatenate([R.T, -R.T])[rng.permutation(6)]
            for j in range(N_PUSH):
                i0 = start + REST + j * L
                f[i0 : i0 + L, part] += pulse[:, None] * rng.uniform(0.5, 1.0) * amp * dirs[j]
    return f


def make_dataset(seed, n_comp=4, n_demos=3):
    rng = np.random.default_rng(seed)
    K_true = np.zeros((n_comp, 6, 6))
    for k in range(n_comp):
        K_true[k, :3, :3] = true_block(rng, *K_TRANS)
        K_true[k, 3:, 3:] = true_block(rng, *K_ROT)
    # attractors in the task frame, then in each demonstration's world (frames differ)
    y_local = np.zeros((n_comp, 7))
    y_local[:, :3] = np.cumsum(rng.normal(scale=STEP[0], size=(n_comp, 3)), axis=0)
    y_local[:, 3:] = quat_exp(np.cumsum(rng.normal(scale=STEP[1], size=(n_comp, 3)), axis=0))
    mu = []
    for _ in range(n_demos):
        pose = np.concatenate([rng.normal(scale=0.3, size=3), quat_exp(rng.normal(size=3))])
        mu.append(to_world(R3S3, Frame.from_pose(pose), y_local))
    mu = np.array(mu)  # (M, K, 7): mu_{k,m}
    seg_of = np.repeat(np.arange(n_comp), SEG)
    f = np.stack([contact_wrench(rng, n_comp) for _ in range(n_demos)])
    x, xd, xdd = simulate_virtual_system(
        mu[:, 0], mu[:, seg_of], f, K_true[seg_of], 40.0 * np.eye(6), dt=DT
    )
    return dict(K_true=K_true, x=x, xd=xd, xdd=xdd, f=f, mu=mu, seg_of=seg_of, n_comp=n_comp)


def one_hot(seg_of, n_comp):
    p = np.zeros((len(seg_of), n_comp))
    p[np.arange(len(seg_of)), seg_of] = 1.0
    return p


def soft(seg_of, n_comp, width):
    """Logistic hand-over of ``width`` samples at every boundary; rows sum to 1."""
    t = np.arange(len(seg_of)) + 0.5
    past = np.stack([expit((t - k * SEG) / width) for k in range(1, n_comp)], axis=1)
    hi = np.concatenate([np.ones((len(t), 1)), past], axis=1)
    lo = np.concatenate([past, np.zeros((len(t), 1))], axis=1)
    return hi - lo


def inputs(data, resp):
    n = len(data["x"])
    u = [control_input(data["xd"][m], data["xdd"][m], data["f"][m]) for m in range(n)]
    return list(data["x"]), u, [resp] * n, list(data["mu"])


def block_errors(K, K_true):
    """Relative Frobenius error of each component's translational and rotational block."""
    out = np.zeros((len(K), 2))
    for k in range(len(K)):
        for b, sl in enumerate((slice(0, 3), slice(3, 6))):
            out[k, b] = np.linalg.norm(K[k, sl, sl] - K_true[k, sl, sl]) / np.linalg.norm(
                K_true[k, sl, sl]
            )
    return out


@pytest.fixture(scope="module")
def data():
    return make_dataset(seed=7)


@pytest.fixture(scope="module")
def small():
    """A short data set for validation tests."""
    rng = np.random.default_rng(3)
    T, K = 60, 3
    x = R3S3.exp(np.tile(R3S3.identity(), (T, 1)), rng.normal(size=(T, 6)) * 0.1)
    u = rng.normal(size=(T, 6)) * 10
    p = rng.dirichlet(np.ones(K), size=T)
    mu = R3S3.exp(np.tile(R3S3.identity(), (K, 1)), rng.normal(size=(K, 6)) * 0.1)
    return [x, x.copy()], [u, u.copy()], [p, p.copy()], [mu, mu.copy()]


# --- the key test: recovery of known stiffness -------------------------------------------------
def test_generated_truth_is_anisotropic_non_diagonal_and_inside_the_bounds(data):
    b = StiffnessBounds()
    for K in data["K_true"]:
        for sl, lo, hi in (
            (slice(0, 3), b.trans_min, b.trans_max),
            (slice(3, 6), b.rot_min, b.rot_max),
        ):
            blk = K[sl, sl]
            ev = np.linalg.eigvalsh(blk)
            assert lo < ev.min() and ev.max() < hi
            assert ev.max() / ev.min() > 3.0  # anisotropic
            assert np.abs(blk - np.diag(np.diag(blk))).max() > 0.05 * ev.max()  # non-diagonal
    # the demonstrations' frames differ: the per-demonstration means do
    assert np.linalg.norm(data["mu"][0, :, :3] - data["mu"][1, :, :3]) > 0.1


def test_wls_recovers_known_stiffness_one_hot(data):
    res = optimize_stiffness(*inputs(data, one_hot(data["seg_of"], data["n_comp"])))
    err = block_errors(res.K, data["K_true"])
    # the data obey the model exactly, so recovery is exact up to solver tolerance
    assert err.max() < 1e-4, err
    assert res.status == ["optimal"] * data["n_comp"]
    assert np.all(res.wls_value < 1e-10)


@pytest.mark.parametrize("width", [1.0, 2.0])
def test_wls_recovers_known_stiffness_soft_responsibilities(data, width):
    """Soft hand-over at the boundaries: samples driven by one attractor are partly attributed to
    the neighbour. They bias the estimate (the residual there is of the order of the deflection
    times the stiffness ratio of the two components); with hand-overs of 1-2 samples (p between
    0.05 and 0.95 over +-3..6 samples, at 1 kHz) the error stays below 5%: at most 1.9 % (1
    sample) and 3.9 % (2 samples, also with finite-difference derivatives) over seeds 0-9; 5.9 %
    at 3 samples.
    """
    resp = soft(data["seg_of"], data["n_comp"], width)
    assert 0.0 < resp[SEG - 3 : SEG + 3, 0].min() < resp[SEG - 3 : SEG + 3, 0].max() < 1.0
    res = optimize_stiffness(*inputs(data, resp))
    err = block_errors(res.K, data["K_true"])
    assert err.max() < 0.05, err


def test_wls_recovers_known_stiffness_from_finite_differences(data):
    """Velocities and accelerations from the logged poses (central differences on the manifold),
    as a pipeline without a state estimator would compute them."""
    resp = soft(data["seg_of"], data["n_comp"], 2.0)[2:-2]
    xs, us, ps = [], [], []
    for m in range(len(data["x"])):
        x = data["x"][m]
        xd = R3S3.log(x[:-2], x[2:]) / (2 * DT)  # at samples 1..T-2
        xdd = (xd[2:] - xd[:-2]) / (2 * DT)  # at samples 2..T-3
        xs.append(x[2:-2])
        us.append(control_input(xd[1:-1], xdd, data["f"][m][2:-2]))
        ps.append(resp)
    res = optimize_stiffness(xs, us, ps, list(data["mu"]))
    err = block_errors(res.K, data["K_true"])
    assert err.max() < 0.05, err


def test_per_demonstration_means_are_needed(data):
    """Using one demonstration's global means for all (frames differ) ruins the estimate."""
    x, u, p, mu = inputs(data, one_hot(data["seg_of"], data["n_comp"]))
    res = optimize_stiffness(x, u, p, [mu[0]] * len(mu))
    assert block_errors(res.K, data["K_true"]).max() > 0.2


# --- the paper's objective (eq. 7 literally) ---------------------------------------------------
def test_paper_objective_reaches_zero_but_does_not_identify_the_stiffness(data):
    """|| sum_m eps_m || is 6 equations for the 12 unknowns of the two symmetric blocks: the
    truth makes it zero, but so does a whole set of other compliances, and the solver returns
    one of them (in unexcited directions the centre of the compliance bounds)."""
    x, u, p, mu = inputs(data, one_hot(data["seg_of"], data["n_comp"]))
    res = optimize_stiffness(x, u, p, mu, objective="paper")
    truth = optimize_stiffness(x, u, p, mu, objective="wls")
    assert res.objective == "paper"
    assert np.allclose(res.objective_value, res.paper_value)
    # a minimiser: at least as good as the truth (which is ~0)
    assert np.all(res.paper_value <= truth.paper_value + 1e-6)
    # the stacked residual equations hold block by block: S U = E
    stats = sufficient_statistics(x, u, p, mu)
    for k in range(data["n_comp"]):
        r = stats["E"][k] - res.S[k] @ stats["U"][k]
        assert np.linalg.norm(r) <= 1e-6 * np.linalg.norm(stats["E"][k]) + 1e-9
    _assert_within_bounds(res, StiffnessBounds())
    # only one direction per block is set by the data; the middle eigenvalue sits near the centre
    # of the compliance bounds, 2 / (1/K_min + 1/K_max), whatever the demonstrated stiffness
    centre = (2 / (1 / 50 + 1 / 3000), 2 / (1 / 5 + 1 / 300))
    for blocks, c in ((res.K_trans, centre[0]), (res.K_rot, centre[1])):
        assert np.allclose(np.linalg.eigvalsh(blocks)[:, 1], c, rtol=0.15)
    # ... so not the demonstrated stiffness, unlike the wls objective
    assert block_errors(res.K, data["K_true"]).max() > 0.2
    assert block_errors(truth.K, data["K_true"]).max() < 1e-4


def test_paper_objective_is_well_posed_in_one_dimension():
    """With one unknown per component (R^1), eq. 7 determines the stiffness: both objectives
    give it back."""
    rng = np.random.default_rng(0)
    n_comp, seg, M = 3, 800, 2
    k_true = np.array([150.0, 900.0, 2400.0])
    seg_of = np.repeat(np.arange(n_comp), seg)
    T = n_comp * seg
    man = Euclidean(1)
    xs, us, ps, mus = [], [], [], []
    for m in range(M):
        mu = np.array([[0.0], [0.01], [0.03]]) + rng.normal(scale=0.1)  # frame shift per demo
        t = np.arange(T) * DT
        f = (20 * np.sin(2 * np.pi * 1.3 * t + m) + 10 * np.sin(2 * np.pi * 0.4 * t))[:, None]
        x, xd, xdd = simulate_virtual_system(
            mu[0],
            mu[seg_of],
            f,
            k_true[seg_of][:, None, None],
            40.0 * np.eye(1),
            dt=DT,
            manifold=man,
        )
        xs.append(x)
        us.append(control_input(xd, xdd, f, 40.0 * np.eye(1)))
        ps.append(one_hot(seg_of, n_comp))
        mus.append(mu)
    for objective in ("paper", "wls"):
        res = optimize_stiffness(xs, us, ps, mus, objective=objective, manifold=man)
        assert np.allclose(res.K[:, 0, 0], k_true, rtol=1e-5), (objective, res.K[:, 0, 0])
        assert res.block_kinds == ["translational"]


# --- bounds, PSD --------------------------------------------------------------------------------
def _assert_within_bounds(res: StiffnessResult, bounds: StiffnessBounds, rtol=1e-9):
    kmin, kmax = bounds.resolve(res.n_components, res.block_kinds)
    for k in range(res.n_components):
        K = res.K[k]
        assert np.array_equal(K, K.T)  # symmetric
        assert np.array_equal(res.S[k], res.S[k].T)
        assert np.allclose(res.S[k] @ K, np.eye(len(K)), atol=1e-9)
        for b, sl in enumerate(res.block_slices):
            ev = np.linalg.eigvalsh(K[sl, sl])
            assert ev.min() >= kmin[k, b] * (1 - rtol), (k, b, ev)
            assert ev.max() <= kmax[k, b] * (1 + rtol), (k, b, ev)
            assert np.linalg.eigvalsh(res.S[k][sl, sl]).min() > 0
        # block-diagonal
        if len(res.block_slices) == 2:
            assert np.all(K[:3, 3:] == 0) and np.all(K[3:, :3] == 0)


@pytest.mark.parametrize("objective", ["wls", "paper"])
def test_binding_bounds_are_respected(data, objective):
    bounds = StiffnessBounds(trans_min=400.0, trans_max=1200.0, rot_min=100.0, rot_max=200.0)
    res = optimize_stiffness(
        *inputs(data, one_hot(data["seg_of"], data["n_comp"])), objective=objective, bounds=bounds
    )
    _assert_within_bounds(res, bounds)
    # the truth lies partly outside: some eigenvalues sit on the bounds
    ev = np.concatenate([np.linalg.eigvalsh(res.K_trans), np.linalg.eigvalsh(res.K_rot)], axis=1)
    on_bound = (
        np.isclose(ev, 400) | np.isclose(ev, 1200) | np.isclose(ev, 100) | np.isclose(ev, 200)
    )
    assert on_bound.any()


def test_per_component_bounds(data):
    n = data["n_comp"]
    bounds = StiffnessBounds(
        trans_min=np.full(n, 50.0), trans_max=np.linspace(500, 3000, n), rot_min=5.0, rot_max=300.0
    )
    res = optimize_stiffness(*inputs(data, one_hot(data["seg_of"], n)), bounds=bounds)
    _assert_within_bounds(res, bounds)
    with pytest.raises(ValueError, match="trans_max: 2 values for 4 components"):
        optimize_stiffness(
            *inputs(data, one_hot(data["seg_of"], n)), bounds=StiffnessBounds(trans_max=[1, 2])
        )


def test_equal_bounds_fix_the_stiffness(small):
    res = optimize_stiffness(*small, bounds=StiffnessBounds(500.0, 500.0, 50.0, 50.0))
    assert np.allclose(res.K, np.diag([500.0] * 3 + [50.0] * 3), rtol=1e-9)


def test_infeasible_bounds_name_the_component(small):
    bounds = StiffnessBounds(trans_min=[50, 50, 800], trans_max=[3000, 3000, 600])
    with pytest.raises(StiffnessError, match="component 2: infeasible translational") as exc:
        optimize_stiffness(*small, bounds=bounds)
    assert exc.value.component == 2
    with pytest.raises(StiffnessError, match="component 0: infeasible rotational"):
        optimize_stiffness(*small, bounds=StiffnessBounds(rot_min=400.0, rot_max=300.0))
    with pytest.raises(ValueError, match="finite and > 0"):
        StiffnessBounds(trans_min=0.0)
    with pytest.raises(ValueError, match="finite and > 0"):
        StiffnessBounds(rot_max=np.inf)


def test_unexcited_block_stays_within_bounds(small):
    """No rotational input at all: the data say nothing about the rotational stiffness; the
    result is still a valid stiffness inside the bounds, and the excitation reports it."""
    x, u, p, mu = small
    u = [ui * np.r_[np.ones(3), np.zeros(3)] for ui in u]
    res = optimize_stiffness(x, u, p, mu)
    _assert_within_bounds(res, StiffnessBounds())
    assert np.allclose(res.excitation[:, 1], 0.0)
    assert np.all(res.excitation[:, 0] > 0)


# --- failures are errors -------------------------------------------------------------------------
def test_failed_solve_raises_naming_the_component_and_does_not_leak_settings(small):
    with pytest.raises(StiffnessError, match="component 0: .*status") as exc:
        optimize_stiffness(*small, solver_options={"max_iter": 1})
    assert exc.value.component == 0 and exc.value.status != "optimal"
    # the cached problem must not keep max_iter = 1 for the next call
    res = optimize_stiffness(*small)
    assert res.status == ["optimal"] * 3


def test_component_without_data(small):
    x, u, p, mu = small
    p = [pi.copy() for pi in p]
    for pi in p:
        pi[:, 1] = 0.0
    with pytest.raises(StiffnessError, match="component 1: total responsibility") as exc:
        optimize_stiffness(x, u, p, mu)
    assert exc.value.status == "no_data"


def test_rejects_nan(small):
    x, u, p, mu = small
    for which, idx in (("x", (4, 1)), ("u", (5, 2)), ("p", (3, 0)), ("mu", (1, 0))):
        args = {"x": list(x), "u": list(u), "p": list(p), "mu": list(mu)}
        bad = args[which][1].copy()
        bad[idx] = np.nan
        args[which][1] = bad
        with pytest.raises(ValueError, match=r"\[1\].*(NaN|non-finite)"):
            optimize_stiffness(args["x"], args["u"], args["p"], args["mu"])


def test_rejects_bad_input(small):
    x, u, p, mu = small
    with pytest.raises(ValueError, match=r"u_list\[0\]: expected shape"):
        optimize_stiffness(x, [u[0][:-1], u[1]], p, mu)
    with pytest.raises(ValueError, match=r"resp_list\[1\]: 2 components"):
        optimize_stiffness(x, u, [p[0], p[1][:, :2]], mu)
    with pytest.raises(ValueError, match=r"mu_list\[0\]: expected the 3 global means"):
        optimize_stiffness(x, u, p, [mu[0][:2], mu[1]])
    with pytest.raises(ValueError, match="mu_list: 1 entries for 2"):
        optimize_stiffness(x, u, p, mu[:1])
    with pytest.raises(ValueError, match=r"responsibilities must lie in \[0, 1\]"):
        optimize_stiffness(x, u, [p[0] * 1.5, p[1]], mu)
    with pytest.raises(ValueError, match=r"responsibilities must lie in \[0, 1\]"):
        optimize_stiffness(x, u, [p[0], -p[1]], mu)
    bad_mu = mu[1].copy()
    bad_mu[0, 3:] *= 1.1
    with pytest.raises(ValueError, match="unit quaternion"):
        optimize_stiffness(x, u, p, [mu[0], bad_mu])
    with pytest.raises(ValueError, match="objective must be one of"):
        optimize_stiffness(x, u, p, mu, objective="l1")
    with pytest.raises(ValueError, match="no demonstrations"):
        optimize_stiffness([], [], [], [])


# --- statistics and diagnostics -----------------------------------------------------------------
def test_sufficient_statistics_reproduce_the_wls_objective(small):
    res = optimize_stiffness(*small)
    st = sufficient_statistics(*small)
    for k in range(res.n_components):
        S = res.S[k]
        val = st["c"][k].sum() - 2 * np.sum(S * st["B"][k]) + np.trace(S @ st["C"][k] @ S)
        assert val == pytest.approx(res.wls_value[k], rel=1e-8)
    # the wls optimum beats any other feasible compliance, e.g. the truth-agnostic middle
    mid = np.diag([2 / (1 / 50 + 1 / 3000)] * 3 + [2 / (1 / 5 + 1 / 300)] * 3)
    Sm = np.linalg.inv(mid)
    for k in range(res.n_components):
        val = st["c"][k].sum() - 2 * np.sum(Sm * st["B"][k]) + np.trace(Sm @ st["C"][k] @ Sm)
        assert res.wls_value[k] <= val + 1e-12


def test_result_diagnostics(data):
    n = data["n_comp"]
    res = optimize_stiffness(*inputs(data, one_hot(data["seg_of"], n)))
    assert res.K.shape == res.S.shape == (n, 6, 6)
    assert np.allclose(res.weight, 3 * SEG)
    assert res.excitation.shape == (n, 2, 3) and np.all(res.excitation > 0)
    assert res.rms_residual.shape == (n, 2)
    assert np.all(res.solve_time > 0) and np.all(res.solver_time > 0)
    assert res.total_time >= res.solve_time.sum()
    assert np.array_equal(res.K_trans, res.K[:, :3, :3])
    assert np.array_equal(res.K_rot, res.K[:, 3:, 3:])


# --- one joint solve for all components ------------------------------------------------------
@pytest.mark.parametrize("objective", ["wls", "paper"])
def test_joint_solve_equals_the_per_component_solves(data, objective):
    """All components in one Clarabel call give what each component solved alone gives (the
    problem is separable), to solver tolerance."""
    n = data["n_comp"]
    x, u, p, mu = inputs(data, soft(data["seg_of"], n, 2.0))
    joint = optimize_stiffness(x, u, p, mu, objective=objective)
    for k in range(n):
        alone = optimize_stiffness(x, u, [pi[:, k : k + 1] for pi in p],
                                   [m[k : k + 1] for m in mu], objective=objective)
        rel = np.linalg.norm(joint.S[k] - alone.S[0]) / np.linalg.norm(alone.S[0])
        # wls: a unique minimiser; paper: a set of minimisers (module docstring), the interior
        # point lands near its centre either way, and the objective values agree
        assert rel < (1e-4 if objective == "wls" else 1e-2), (k, rel)
        assert joint.objective_value[k] == pytest.approx(alone.objective_value[0], rel=1e-4,
                                                         abs=1e-8)
    assert joint.joint_solve_time > 0
    assert joint.solve_time.sum() == pytest.approx(joint.joint_solve_time)


def test_centred_inputs_equal_explicitly_centred_data(small):
    """``centre_inputs`` is the residual ``e - S (u - ubar_{k,m})``: the same as passing each
    component its own centred inputs."""
    x, u, p, mu = small
    res = optimize_stiffness(x, u, p, mu, centre_inputs=True)
    for k in range(p[0].shape[1]):
        uc = [ui - (pi[:, k : k + 1] * ui).sum(axis=0) / pi[:, k].sum()
              for ui, pi in zip(u, p, strict=True)]
        alone = optimize_stiffness(x, uc, [pi[:, k : k + 1] for pi in p],
                                   [m[k : k + 1] for m in mu])
        # interior-point tolerance: entries agree to ~1e-4 of the block's largest compliance
        tol = 1e-4 * np.abs(alone.S[0]).max()
        assert np.allclose(res.S[k], alone.S[0], rtol=1e-4, atol=tol)
        assert res.wls_value[k] == pytest.approx(alone.wls_value[0], rel=1e-6)
        assert res.excitation[k] == pytest.approx(alone.excitation[0], rel=1e-9)


# --- the MAP prior -------------------------------------------------------------------------------
def test_prior_gives_the_closed_form_average_in_one_dimension():
    """On R^1 the prior's solution is ``c = (sum p e u + lambda c0) / (sum p u^2 + lambda)``,
    ``lambda = w var``: the data's and the prior's compliance averaged with the weights
    ``var(u)`` and ``var`` (StiffnessPrior docstring)."""
    man = Euclidean(1)
    rng = np.random.default_rng(5)
    T = 400
    u = rng.normal(scale=2.0, size=(T, 1))
    x = 0.02 - u / 1500.0 + rng.normal(scale=2e-4, size=(T, 1))  # data say K = 1500 N/m
    mu = np.array([[0.02]])
    p = np.ones((T, 1))
    e = mu[0, 0] - x[:, 0]
    bounds = StiffnessBounds(trans_min=50.0, trans_max=1e5)
    for var in (0.0, 0.5, 4.0, 100.0):
        prior = StiffnessPrior(K_trans=400.0, var_trans=var)
        res = optimize_stiffness([x], [u], [p], [mu], manifold=man, bounds=bounds, prior=prior)
        lam = var * T
        c = ((e * u[:, 0]).sum() + lam / 400.0) / ((u[:, 0] ** 2).sum() + lam)
        assert res.S[0, 0, 0] == pytest.approx(c, rel=1e-5)
        assert res.prior_weight[0, 0] == pytest.approx(lam)
        assert res.objective_value[0] == pytest.approx(res.wls_value[0] + res.prior_value[0])
    # weak prior: the data's 1500 N/m; strong prior: the prior's 400 N/m
    weak = optimize_stiffness([x], [u], [p], [mu], manifold=man, bounds=bounds,
                              prior=StiffnessPrior(var_trans=1e-3))
    strong = optimize_stiffness([x], [u], [p], [mu], manifold=man, bounds=bounds,
                                prior=StiffnessPrior(var_trans=1e4))
    assert weak.K[0, 0, 0] == pytest.approx(1500.0, rel=0.03)
    assert strong.K[0, 0, 0] == pytest.approx(400.0, rel=0.01)


def test_prior_decides_the_directions_the_data_do_not_excite(data):
    """Rotational inputs removed: without a prior the rotational stiffness is whatever the
    solver lands on; with one it is the prior's, while the excited translational blocks stay
    close to the no-prior solution (the data win where they carry information)."""
    n = data["n_comp"]
    x, u, p, mu = inputs(data, one_hot(data["seg_of"], n))
    u = [ui.copy() for ui in u]
    for ui in u:
        ui[:, 3:] = 0.0
    free = optimize_stiffness(x, u, p, mu)
    prior = StiffnessPrior(K_trans=400.0, K_rot=40.0, var_trans=0.01, var_rot=1.0)
    res = optimize_stiffness(x, u, p, mu, prior=prior)
    assert np.allclose(res.K[:, 3:, 3:], 40.0 * np.eye(3), rtol=1e-5)
    assert np.abs(block_errors(res.K, free.K)[:, 0]).max() < 0.05
    assert np.all(res.excitation[:, 1] == pytest.approx(0.0, abs=1e-12))


def test_prior_validation(small):
    with pytest.raises(ValueError, match="wls objective only"):
        optimize_stiffness(*small, objective="paper", prior=StiffnessPrior())
    with pytest.raises(ValueError, match="expected a StiffnessPrior"):
        optimize_stiffness(*small, prior={"var_trans": 1.0})
    with pytest.raises(ValueError, match="K_trans"):
        StiffnessPrior(K_trans=0.0)
    with pytest.raises(ValueError, match="var_rot"):
        StiffnessPrior(var_rot=-1.0)
    with pytest.raises(ValueError, match="var_trans"):
        StiffnessPrior(var_trans=float("nan"))


# --- the compiled statistics, residuals and Karcher means equal the numpy reference ------------
def _random_case(rng, T=60, K=4, zero_col=True):
    x = R3S3.exp(np.r_[0.3, -0.1, 0.4, 1.0, 0.0, 0.0, 0.0], rng.normal(scale=0.2, size=(T, 6)))
    u = rng.normal(scale=5.0, size=(T, 6))
    p = rng.dirichlet(np.full(K, 0.4), size=T)
    if zero_col:
        p[:, 1] = 0.0  # a component without weight in this demonstration
    mu = R3S3.exp(x[:K], rng.normal(scale=0.05, size=(K, 6)))
    return x, u, p, mu


@pytest.mark.parametrize("centre", [False, True])
@pytest.mark.parametrize("seed", range(5))
def test_compiled_statistics_and_residuals_equal_numpy(seed, centre):
    import lfd.stiffness as st

    rng = np.random.default_rng(seed)
    data = [_random_case(rng, T=40 + 10 * m) for m in range(3)]
    a = st._statistics_r3s3(data, centre)
    b = st._statistics_numpy(R3S3, data, centre)
    for key in b:
        # (centred: U is a sum of round-off around 0, hence the absolute tolerance)
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-10)
    S = np.stack([np.diag(1.0 / rng.uniform(100, 3000, size=6)) for _ in range(4)])
    slices = [slice(0, 3), slice(3, 6)]
    w = np.where(b["weight"] > 0, b["weight"], 1.0)
    for va, vb in zip(st._evaluate(R3S3, data, S, slices, w, centre),
                      st._evaluate_numpy(R3S3, data, S, slices, w, centre), strict=True):
        np.testing.assert_allclose(va, vb, rtol=1e-11, atol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_karcher_means_equal_weighted_mean(seed):
    from lfd.gaussians import weighted_mean
    from lfd.stiffness import karcher_means

    rng = np.random.default_rng(seed)
    x, _, p, _ = _random_case(rng, T=80, K=5)
    got = karcher_means(x, p, min_weight=1e-9)
    for k in range(p.shape[1]):
        want = weighted_mean(R3S3, x, p[:, k]) if p[:, k].sum() > 1e-9 else x[0]
        np.testing.assert_allclose(got[k], want, atol=1e-12)
    # the mean is a stationary point: the weighted Log maps sum to zero
    k = 0
    np.testing.assert_allclose(p[:, k] @ R3S3.log(got[k][None], x), 0.0, atol=1e-10)
    with pytest.raises(ValueError, match="expected x"):
        karcher_means(x[:, :3], p)


# --- the pieces of the fit ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
def test_stiffness_from_compliance_is_the_blockwise_inverse(seed):
    import lfd.stiffness as st

    rng = np.random.default_rng(seed)
    S = np.zeros((4, 6, 6))
    for k in range(4):
        for sl, lo, hi in ((slice(0, 3), *K_TRANS), (slice(3, 6), *K_ROT)):
            S[k, sl, sl] = np.linalg.inv(true_block(rng, lo, hi))
    K = st._stiffness_from_compliance(S, [slice(0, 3), slice(3, 6)])
    np.testing.assert_allclose(K, np.linalg.inv(S), rtol=1e-10, atol=1e-9)
    np.testing.assert_array_equal(K, np.swapaxes(K, -1, -2))
    np.testing.assert_array_equal(K[:, :3, 3:], 0.0)


def test_prior_value_and_excitation_equal_loops(small):
    """The evaluation pieces against loops: ``sum_b lambda_kb ||S_kb - I / K0_b||_F^2`` and
    the eigenvalues of ``sum_t p_tk u_t u_t^T / sum_t p_tk`` per block."""
    import lfd.stiffness as st

    x_list, u_list, resp_list, mu_list = small
    rng = np.random.default_rng(8)
    slices, kinds = [slice(0, 3), slice(3, 6)], ["translational", "rotational"]
    K = resp_list[0].shape[1]
    S = np.stack([np.diag(1.0 / rng.uniform(50, 3000, size=6)) for _ in range(K)])
    prior = StiffnessPrior(K_trans=500.0, K_rot=30.0, var_trans=2.0, var_rot=0.5)
    lam = rng.uniform(1.0, 10.0, size=(K, 2))
    got = st._prior_value(S, prior, lam, slices, kinds)
    for k in range(K):
        want = 0.0
        for b, (sl, k0) in enumerate(zip(slices, (500.0, 30.0), strict=True)):
            want += lam[k, b] * sum((S[k, sl, sl][i, j] - (i == j) / k0) ** 2
                                    for i in range(3) for j in range(3))
        assert got[k] == pytest.approx(want, rel=1e-12)
    np.testing.assert_array_equal(st._prior_value(S, None, lam, slices, kinds), 0.0)
    stats = sufficient_statistics(x_list, u_list, resp_list, mu_list)
    exc = st._excitation(stats, stats["weight"], slices)
    for k in range(K):
        C = sum(p[t, k] * np.outer(u[t], u[t]) for u, p in zip(u_list, resp_list, strict=True)
                for t in range(len(u)))
        w = sum(p[:, k].sum() for p in resp_list)
        for b, sl in enumerate(slices):
            np.testing.assert_allclose(exc[k, b], np.linalg.eigvalsh(C[sl, sl] / w), rtol=1e-9)
