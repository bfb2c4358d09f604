"""Tests of lfd.viterbi (paper eq. 2) against brute-force enumeration of all sequences.

The oracle, :func:`lfd.reference.hsmm_sequence_scores`, enumerates *every* component sequence of
length T (K**T of them), splits each into its runs and scores it straight from the definition
(module docstring of lfd.viterbi, eq. (*)), with its own duration table. Nothing of the dynamic
programme is shared with it.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lfd.reference import duration_log_probs, hsmm_sequence_scores, hsmm_viterbi_literal
from lfd.viterbi import (
    default_max_duration,
    hsmm_viterbi,
    log_duration_probs,
    segments,
    sequence_log_prob,
)

NEG = -np.inf


# ---------------------------------------------------------------------------------------------
# The oracle: lfd.reference (every sequence scored from the definition; the literal eq. 2)
# ---------------------------------------------------------------------------------------------
def oracle_durations(mu, sd, D):
    return duration_log_probs(mu, sd, D)


def brute_force(log_pi, log_trans, mu, sd, log_obs, T, final=None, D=None, censored=False):
    """Scores of all K**T sequences (rows of ``S``, in itertools.product order)."""
    return hsmm_sequence_scores(log_pi, log_trans, mu, sd, log_obs, T, final, D, censored)


def random_problem(rng, K, T, t, with_final, p_neginf=0.15):
    log_pi = np.log(rng.dirichlet(np.ones(K)))
    log_pi[rng.random(K) < p_neginf] = NEG
    log_trans = rng.normal(-1.0, 1.0, (K, K))
    log_trans[rng.random((K, K)) < p_neginf] = NEG
    np.fill_diagonal(log_trans, rng.normal(0.0, 1.0, K))  # must be ignored
    mu = rng.uniform(0.3, 6.0, K)
    sd = rng.uniform(0.3, 3.0, K)
    log_obs = rng.normal(-3.0, 3.0, (t, K))
    log_obs[rng.random((t, K)) < p_neginf / 3] = NEG
    final = rng.normal(-3.0, 3.0, K) if with_final else None
    if final is not None:
        final[rng.random(K) < p_neginf] = NEG
    return log_pi, log_trans, mu, sd, log_obs, final


def check_against_oracle(log_pi, log_trans, mu, sd, log_obs, T, final, D, censored):
    S, score = brute_force(log_pi, log_trans, mu, sd, log_obs, T, final, D, censored)
    best = score.max()
    kw = dict(
        log_obs_final=final, max_duration=D, final_segment="censored" if censored else "complete"
    )
    if best == NEG:
        with pytest.raises(ValueError, match="no (feasible|component) sequence"):
            hsmm_viterbi(log_pi, log_trans, mu, sd, log_obs, T, **kw)
        return
    s, logp = hsmm_viterbi(log_pi, log_trans, mu, sd, log_obs, T, return_log_prob=True, **kw)
    assert s.shape == (T,) and s.dtype.kind == "i"
    tol = 1e-9 * max(1.0, abs(best))
    assert logp == pytest.approx(best, abs=tol)
    # the returned sequence really attains the maximum (oracle's own score and the module's)
    idx = int(np.ravel_multi_index(tuple(s), (len(log_pi),) * T))
    assert score[idx] == pytest.approx(best, abs=tol)
    assert sequence_log_prob(s, log_pi, log_trans, mu, sd, log_obs, **kw) == pytest.approx(
        best, abs=tol
    )
    # structure: segments in different components, each at most D long
    segs = segments(s)
    Dm = D if D is not None else default_max_duration(mu, sd, T)
    assert all(length <= Dm for _, _, length in segs)
    assert all(a[0] != b[0] for a, b in zip(segs, segs[1:]))
    order = np.sort(score)[::-1]
    if len(order) == 1 or order[1] < best - 1e-7 * max(1.0, abs(best)):
        np.testing.assert_array_equal(s, S[int(np.argmax(score))])


# ---------------------------------------------------------------------------------------------
# Brute force, random problems
# ---------------------------------------------------------------------------------------------
@st.composite
def problems(draw):
    K = draw(st.integers(1, 3))
    T = draw(st.integers(1, 10 if K <= 2 else 9))
    t = draw(st.integers(0, T))
    with_final = draw(st.booleans()) if t < T else False
    D = draw(st.one_of(st.none(), st.integers(1, T)))
    censored = draw(st.booleans())
    seed = draw(st.integers(0, 2**32 - 1))
    return K, T, t, with_final, D, censored, seed


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_matches_brute_force(prob):
    K, T, t, with_final, D, censored, seed = prob
    rng = np.random.default_rng(seed)
    log_pi, log_trans, mu, sd, log_obs, final = random_problem(rng, K, T, t, with_final)
    check_against_oracle(log_pi, log_trans, mu, sd, log_obs, T, final, D, censored)


@pytest.mark.parametrize("censored", [False, True])
@pytest.mark.parametrize(
    "t, with_final",
    [(0, False), (0, True), (1, False), (4, True), (9, False), (10, False)],
)
def test_brute_force_k3_t10(t, with_final, censored):
    """The largest exhaustive case (3**10 sequences): no observations, missing ones, all."""
    rng = np.random.default_rng(1000 + 10 * t + with_final + 2 * censored)
    log_pi, log_trans, mu, sd, log_obs, final = random_problem(rng, 3, 10, t, with_final, 0.1)
    check_against_oracle(log_pi, log_trans, mu, sd, log_obs, 10, final, None, censored)


def test_brute_force_no_observation_at_all_depends_on_durations_only():
    """t = 0, no final observation: s* is decided by pi, a and the durations alone."""
    log_pi = np.log([0.2, 0.8])
    log_trans = np.array([[NEG, 0.0], [0.0, NEG]])
    mu, sd = np.array([3.0, 2.0]), np.array([0.5, 0.5])
    s = hsmm_viterbi(log_pi, log_trans, mu, sd, np.zeros((0, 2)), 7)
    # start in 1 (pi), 2 steps, then alternate with the modal durations: 1 1 0 0 0 1 1
    np.testing.assert_array_equal(s, [1, 1, 0, 0, 0, 1, 1])
    check_against_oracle(log_pi, log_trans, mu, sd, np.zeros((0, 2)), 7, None, None, False)


def test_final_observation_pulls_the_last_segment():
    """A desired final observation xi_T selects the component that ends the sequence."""
    log_pi = np.log([1.0, 1e-3, 1e-3])
    A = np.array([[0, 0.9, 0.1], [0.5, 0, 0.5], [0.5, 0.5, 0]])
    with np.errstate(divide="ignore"):
        log_trans = np.log(A)
    mu, sd = np.array([3.0, 3.0, 3.0]), np.ones(3)
    no_final = hsmm_viterbi(log_pi, log_trans, mu, sd, None, 6)
    assert no_final[-1] == 1
    final = np.array([-50.0, -50.0, 0.0])
    s = hsmm_viterbi(log_pi, log_trans, mu, sd, None, 6, log_obs_final=final)
    assert s[0] == 0 and s[-1] == 2
    check_against_oracle(log_pi, log_trans, mu, sd, np.zeros((0, 3)), 6, final, None, False)


def test_t_equals_one_is_papers_delta_1():
    """T = 1: delta_1(k) = b_k(xi_1) pi_k p_k(1) (paper eq. 2, second line)."""
    log_pi = np.log([0.5, 0.3, 0.2])
    mu, sd = np.array([1.0, 5.0, 1.0]), np.array([1.0, 1.0, 0.5])
    b = np.array([[-1.0, -0.5, -1.2]])
    lp1 = log_duration_probs(mu, sd, 1)[:, 0]  # normalised over d = 1..1: log 1 = 0
    np.testing.assert_allclose(lp1, 0.0)
    s, logp = hsmm_viterbi(log_pi, np.zeros((3, 3)), mu, sd, b, 1, return_log_prob=True)
    score = log_pi + b[0] + lp1
    assert s[0] == int(np.argmax(score))
    assert logp == pytest.approx(score.max())


# ---------------------------------------------------------------------------------------------
# The literal O(T K^2 D) recursion of eq. 2 (lfd.reference), for problems too big to enumerate
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scale", [1.0, 1e4])
def test_long_sequence_matches_literal_recursion(scale):
    """T = 120, K = 6 with -inf observations and large log-densities (accuracy of the shifts)."""
    rng = np.random.default_rng(7)
    K, T, t = 6, 120, 70
    log_pi, log_trans, _, _, log_obs, final = random_problem(rng, K, T, t, True, 0.1)
    mu, sd = rng.uniform(5, 25, K), rng.uniform(1, 6, K)
    log_obs = log_obs * scale
    final = final * scale
    B = np.zeros((T, K))
    B[:t] = log_obs
    B[T - 1] = final
    D = default_max_duration(mu, sd, T)
    ref = hsmm_viterbi_literal(log_pi, log_trans, mu, sd, B, D)
    s, logp = hsmm_viterbi(
        log_pi, log_trans, mu, sd, log_obs, T, log_obs_final=final, return_log_prob=True
    )
    assert logp == pytest.approx(ref, rel=1e-11, abs=1e-9)
    assert sequence_log_prob(s, log_pi, log_trans, mu, sd, log_obs, log_obs_final=final) == (
        pytest.approx(ref, rel=1e-11, abs=1e-9)
    )


def test_large_problem_runs_and_is_consistent():
    """The control-loop size (T = 600, K = 24): the sequence scores what the recursion says."""
    rng = np.random.default_rng(3)
    K, T = 24, 600
    log_pi = np.log(rng.dirichlet(np.ones(K)))
    A = rng.dirichlet(np.ones(K), size=K)
    log_trans = np.log(A)
    mu, sd = rng.uniform(10, 40, K), rng.uniform(2, 8, K)
    log_obs = rng.normal(-20, 10, (250, K))
    final = rng.normal(-20, 10, K)
    s, logp = hsmm_viterbi(
        log_pi, log_trans, mu, sd, log_obs, T, log_obs_final=final, return_log_prob=True
    )
    assert s.shape == (T,)
    assert sequence_log_prob(s, log_pi, log_trans, mu, sd, log_obs, log_obs_final=final) == (
        pytest.approx(logp, rel=1e-12)
    )


# ---------------------------------------------------------------------------------------------
# Documented choices
# ---------------------------------------------------------------------------------------------
def test_duration_table_is_normalised_gaussian():
    mu, sd = np.array([3.0, 10.0, 0.2]), np.array([1.0, 4.0, 2.0])
    D = 12
    lp = log_duration_probs(mu, sd, D)
    ref, ref_s = oracle_durations(mu, sd, D)
    np.testing.assert_allclose(lp, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.exp(lp).sum(axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(log_duration_probs(mu, sd, D, survival=True), ref_s, atol=1e-12)
    np.testing.assert_allclose(log_duration_probs(mu, sd, D, survival=True)[:, 0], 0.0, atol=1e-12)
    # very narrow durations do not underflow in log space
    lp = log_duration_probs(np.array([5.0]), np.array([1e-3]), 10)
    assert lp[0, 4] == pytest.approx(0.0, abs=1e-12) and np.isfinite(lp).all()


def test_default_max_duration():
    assert default_max_duration([3.0, 10.0], [1.0, 2.0], 100) == 18
    assert default_max_duration([3.0, 10.0], [1.0, 2.0], 12) == 12  # capped by T
    assert default_max_duration([0.1], [0.1], 100) == 1
    assert default_max_duration([2.0], [0.25], 100) == 3


def test_diagonal_of_transitions_is_ignored():
    rng = np.random.default_rng(5)
    log_pi, log_trans, mu, sd, log_obs, final = random_problem(rng, 3, 8, 3, True, 0.0)
    a = hsmm_viterbi(log_pi, log_trans, mu, sd, log_obs, 8, log_obs_final=final)
    lt = log_trans.copy()
    np.fill_diagonal(lt, NEG)
    b = hsmm_viterbi(log_pi, lt, mu, sd, log_obs, 8, log_obs_final=final)
    np.testing.assert_array_equal(a, b)


def test_complete_versus_censored_last_segment():
    """A short horizon: complete segments want the modal duration, censored ones do not."""
    log_pi = np.log([0.5, 0.5])
    log_trans = np.log([[1.0, 1.0], [1.0, 1.0]])
    mu, sd = np.array([10.0, 2.0]), np.array([1.0, 1.0])
    T = 4
    s_complete = hsmm_viterbi(log_pi, log_trans, mu, sd, None, T, max_duration=12)
    s_censored = hsmm_viterbi(
        log_pi, log_trans, mu, sd, None, T, max_duration=12, final_segment="censored"
    )
    # complete: component 1 lasts its modal 2 steps, component 0 cannot fit 10 steps;
    # censored: a single segment of component 0 that goes on after T is the most likely
    assert segments(s_censored) == [(0, 0, 4)]
    assert segments(s_complete) == [(1, 0, 2), (0, 2, 2)] or segments(s_complete)[-1][0] == 1
    for cens in (False, True):
        check_against_oracle(log_pi, log_trans, mu, sd, np.zeros((0, 2)), T, None, 12, cens)


def test_segments_helper():
    assert segments([2, 2, 0, 1, 1, 1]) == [(2, 0, 2), (0, 2, 1), (1, 3, 3)]
    assert segments(np.array([5])) == [(5, 0, 1)]
    assert segments([]) == []
    with pytest.raises(ValueError, match="1-D"):
        segments(np.zeros((2, 2)))


# ---------------------------------------------------------------------------------------------
# Infeasible problems and input validation
# ---------------------------------------------------------------------------------------------
def test_infeasible_single_component_longer_than_max_duration():
    with pytest.raises(ValueError, match="no component sequence of length T = 5"):
        hsmm_viterbi([0.0], [[0.0]], [2.0], [0.5], None, 5, max_duration=3)


def test_infeasible_step_impossible_for_every_component():
    log_obs = np.array([[0.0, 0.0], [NEG, NEG]])
    with pytest.raises(ValueError, match="at step 2 every component"):
        hsmm_viterbi([0.0, 0.0], np.zeros((2, 2)), [2.0, 2.0], [1.0, 1.0], log_obs, 4)


def _ok():
    return dict(
        log_pi=np.log([0.5, 0.5]),
        log_trans=np.zeros((2, 2)),
        dur_mean=np.array([2.0, 3.0]),
        dur_std=np.array([1.0, 1.0]),
        log_obs=np.zeros((1, 2)),
        T=5,
    )


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(T=0), "T must be >= 1"),
        (dict(T=2.5), "T must be an integer"),
        (dict(T=True), "T must be an integer"),
        (dict(log_pi=np.zeros((2, 1))), "log_pi: expected shape"),
        (dict(log_pi=np.array([np.nan, 0.0])), "log_pi: NaN at index"),
        (dict(log_pi=np.array([np.inf, 0.0])), r"log_pi: \+inf"),
        (dict(log_trans=np.zeros((2, 3))), r"log_trans: expected shape \(2, 2\)"),
        (dict(log_trans=np.array([[0.0, np.nan], [0.0, 0.0]])), "log_trans: NaN"),
        (dict(log_trans=np.array([[0.0, np.inf], [0.0, 0.0]])), r"log_trans: \+inf"),
        (dict(dur_mean=np.array([1.0])), r"dur_mean: expected shape \(2,\)"),
        (dict(dur_mean=np.array([1.0, np.inf])), "dur_mean: must be finite"),
        (dict(dur_std=np.array([1.0, 0.0])), "dur_std: must be finite and > 0"),
        (dict(dur_std=np.array([1.0, -2.0])), "dur_std: must be finite and > 0"),
        (dict(dur_std=np.array([1.0, np.nan])), "dur_std: NaN"),
        (dict(log_obs=np.zeros((6, 2))), "6 observed steps but the horizon is only T = 5"),
        (dict(log_obs=np.zeros((2, 3))), r"log_obs: expected shape \(t, 2\)"),
        (dict(log_obs=np.zeros(2)), r"log_obs: expected shape \(t, 2\)"),
        (dict(log_obs=np.array([[0.0, np.nan]])), r"log_obs: NaN at index \(0, 1\)"),
        (dict(log_obs=np.array([[0.0, np.inf]])), r"log_obs: \+inf"),
        (dict(log_obs_final=np.zeros(3)), r"log_obs_final: expected shape \(2,\)"),
        (dict(log_obs_final=np.array([np.nan, 0.0])), "log_obs_final: NaN"),
        (dict(log_obs=np.zeros((5, 2)), log_obs_final=np.zeros(2)), "must be None when every"),
        (dict(max_duration=0), "max_duration must be >= 1"),
        (dict(max_duration=2.0), "max_duration must be an integer"),
        (dict(final_segment="open"), "final_segment must be"),
    ],
)
def test_validation(change, match):
    kw = _ok()
    kw.update(change)
    with pytest.raises(ValueError, match=match):
        hsmm_viterbi(**kw)


def test_neg_inf_is_allowed_and_nan_never_appears():
    kw = _ok()
    kw["log_obs"] = np.array([[NEG, 0.0]])
    kw["log_pi"] = np.array([NEG, 0.0])
    s = hsmm_viterbi(**kw)
    assert s[0] == 1


def test_sequence_log_prob_rejects_bad_sequences():
    kw = _ok()
    kw.pop("T")
    with pytest.raises(ValueError, match="component indices"):
        sequence_log_prob(np.array([0, 1, 2, 0, 0]), **kw)
    with pytest.raises(ValueError, match="integer array"):
        sequence_log_prob(np.array([0.0, 1.0]), **kw)
    # a segment longer than D scores -inf
    assert sequence_log_prob(np.zeros(5, dtype=int), max_duration=3, **kw) == NEG
