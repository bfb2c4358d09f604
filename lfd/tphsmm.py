"""Task-parameterized hidden semi-Markov model, TP-HSMM (paper Sec. III-A, eq. 1).

The model (paper eq. 1)::

    Theta = { {a_hk}_h, (mu_k^D, sigma_k^D), gamma_k }_{k=1..K},
    gamma_k = (pi_k, {(mu_k^(p), Sigma_k^(p))}_{p=1..P})

has K components; component k has a mixing weight ``pi_k`` shared by all frames, one Gaussian per
frame p (mean ``mu_k^(p)`` on the manifold, covariance ``Sigma_k^(p)`` in the tangent space at the
mean, Zeestraten 2017), transition probabilities ``a_hk`` (h != k) and a Gaussian duration
``N(d | mu_k^D, sigma_k^D)`` in steps.

Learning (:meth:`TPHSMM.fit`)
-----------------------------
1. Every demonstration ``xi_t`` (world frame) is seen from each frame p (``b^(p), A^(p)``, constant
   within a demonstration): ``xi_t^(p) = A^(p)^-1 (xi_t - b^(p))`` (paper Sec. III-A).
2. EM in log space, from a time-based initialisation (every demonstration cut into K segments of
   equal duration), or from the parameters of a fitted model (``fit(..., init=model)``, a warm
   start: local Gaussians, mixing weights, stay probabilities; EM then climbs from there, so it
   reaches the cold fit's optimum only when the data are close to those ``model`` was fitted
   to, see ``tests/test_tphsmm.py`` and :meth:`lfd.skill.ForcefulSkill.fit`). The observation
   density of component k is the product over frames (eq. 1's TP-GMM):
   ``log b_k(xi_t) = sum_p log N(xi_t^(p) | mu_k^(p), Sigma_k^(p))``. The E-step gives
   the responsibilities ``p_{t,k}`` that paper eq. 6 needs, in one of two ways (``topology``):

   * ``"mixture"`` (pbdlib's TP-GMM EM): ``log p_tk = log pi_k + log b_k(xi_t)``, normalised by
     log-sum-exp over k; the components are unordered.
   * ``"left-to-right"`` (default; the paper's "EM tailored to jointly train the HSMM and the
     TP-GMM"): forward-backward over the chain 1 -> 2 -> .. -> K that every demonstration
     traverses from its first to its last step, ``p_tk = P(s_t = k | xi_1..T)``; every visit
     lasts at least ``min_stay * T_m / K`` steps, then one more step with probability ``a_kk``
     (re-estimated). Why the default: the product over frames rewards a component that fits
     *one* demonstration tightly in *every* frame (the frames of one demonstration are fixed), so
     with few demonstrations the mixture EM drifts, iteration after iteration, to components
     that each serve one demonstration, or that serve none (the book's Implementation notes
     give the measurement). Such a model does not generalise to new frames. The chain
     makes every demonstration pass through every component, and the minimum stay keeps it
     from passing through in a step or two.

   M-step per frame: the weighted Karcher mean, ``mu <- Exp_mu(sum_t w_tk Log_mu(xi_t^(p)))``
   (:attr:`TPHSMM.karcher_iter` steps per EM iteration, warm-started at the previous mean: EM's
   own iterations complete the Karcher iteration), and the weighted scatter of
   ``Log_mu(xi_t^(p))`` in the tangent space at the new mean, regularised (below). EM stops
   when the relative change of the objective is below ``tol``. The pieces are methods of their
   own: :meth:`TPHSMM._initial_params` (time-based start), :meth:`TPHSMM._e_step`,
   :meth:`TPHSMM._m_step` and :meth:`TPHSMM._em_converged`.
3. The HSMM part from the most likely state sequences ``s_t = argmax_k p_{t,k}`` of the
   demonstrations (pbdlib's approach): transitions ``a_hk`` count the changes h -> k (h != k),
   the initial distribution counts the first states, durations are the mean and standard
   deviation of the lengths of the runs of each component.

Conventions shared with :mod:`lfd.viterbi` (paper eq. 2): ``log_pi`` (K,) is the log initial
state distribution (the ``pi_k`` of eq. 2; :attr:`TPHSMM.priors` are eq. 1's mixing weights),
``log_trans`` (K, K) holds ``log a_hk`` with ``-inf`` on the diagonal (self-transitions are the
durations' business), ``dur_mean``/``dur_std`` (K,) are in steps (samples of the demonstration).

Design choices (documented once, here)
--------------------------------------
* ``reg`` is the one covariance regulariser, in tangent units squared (m^2 for positions, rad^2
  for rotations on R^3 x S^3), a scalar or one value per tangent dimension. It is the scale of
  an (improper inverse-Wishart) prior ``p(Sigma) ~ exp(-N/(2K) tr(diag(reg) Sigma^-1))`` on every
  covariance, so the M-step is the MAP estimate::

      Sigma_k^(p) = S_k^(p) + N / (K N_k) diag(reg),   N_k = sum_t p_tk

  A component of average occupancy ``N_k = N/K`` gets exactly ``+ reg``; a rarely used one gets
  more. (A plain ``S + reg`` is not the maximiser of any fixed objective, and the
  log-likelihood can *decrease* under it.) EM therefore never decreases the penalised
  log-likelihood ``log p(xi | Theta) - N/(2K) sum_{k,p} tr(diag(reg) Sigma_k^(p)^-1)``, which
  is what :attr:`TPHSMM.log_likelihood_history` records. The default ``1e-6`` is a 1 mm / 1 mrad
  standard deviation: below what the (tremor and sensor-noise laden) attractor demonstrations
  resolve, and enough to keep a component that sits still in one frame invertible.
* Units: ``reg`` (and the LQT's control weight of :meth:`TPHSMM.reproduce`) are given for
  metres. For data in other units pass ``scale`` (units per metre, e.g. 1000 for millimetres):
  ``reg`` is multiplied by ``scale^2`` on the length dimensions (rotations stay in rad^2), so
  the same data in other units gives the same model, in those units. The default ``scale = 1``
  leaves every number as it is.
* ``trans_prior`` is a pseudo-count (a symmetric Dirichlet prior) added to every h != k
  transition and to every initial state. The default 0 keeps pbdlib's behaviour: a transition
  (or a first state) that no demonstration shows is impossible (``-inf``). We keep it so because
  forceful skills are sequences of stages that must not be skipped or reordered (pushing before
  the shaft is aligned breaks parts); with 0 the Viterbi of eq. 2 can only follow demonstrated
  orders. A component no demonstration leaves (the last one) then has a row of ``-inf``: a
  terminal component. Set ``trans_prior > 0`` to make unseen orders unlikely but possible.
* ``min_duration_std`` (steps) floors ``sigma_k^D``: a component seen in only one run, or always
  for the same number of steps (two demonstrations are common in the paper), would otherwise get
  a near-zero duration spread and make the Viterbi's timing rigid. Default 1 step (10 ms at the
  paper's 100 Hz).
* A component that is never the most likely state of any demonstration raises a
  :class:`TPHSMMWarning`: with ``trans_prior = 0`` it is unreachable (``log_pi`` and its column of
  ``log_trans`` are ``-inf``), and its duration is a placeholder (the mean and spread of all runs).
  Use fewer components.

Performance: all K components and P frames are handled at once with batched tangent-space
arrays of shape (P, K, tdim, n) (samples last and contiguous); Log on R^n, S^3 and their
products is a vectorised kernel (the quaternion products of all pairs as one matrix product).
With the chain, component k is only evaluated on the steps it can occupy (a band of about half
of every demonstration when ``min_stay = 0.5``), and the chain's forward-backward runs on those
windows directly, all demonstrations in one compiled call (:func:`_chain_estep`: no scatter of
the emissions into a (K, N) array and no gather of the posteriors back; same arithmetic,
results identical to rounding). It is compiled with numba (``cache=True``: the first call in a
fresh environment compiles; later processes load the cache). No Python loop runs over samples.

Using a model: :meth:`TPHSMM.reproduce` goes from a fitted model and new frames to a reference
trajectory (global GMM, eq. 2 from the start with an optional final observation, LQT) in one
call; :meth:`TPHSMM.from_params` builds a model from given parameters (e.g. another library's).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from lfd.frames import Frame
from lfd.frames import global_gmm as _global_gmm
from lfd.gaussians import LOG2PI
from lfd.io import FormatError, load_archive, save_archive
from lfd.lqt import lqt, lqt_pose
from lfd.manifolds import R3S3, Euclidean, Manifold, Product, Sphere3, quat_conj, quat_right_matrix
from lfd.viterbi import hsmm_viterbi, segments

__all__ = [
    "TPHSMM",
    "TPHSMMWarning",
    "Reproduction",
    "TPHSMM_KIND",
    "TPHSMM_VERSION",
    "DEFAULT_REG",
    "DEFAULT_DT",
]

TPHSMM_KIND = "lfd.tphsmm"
TPHSMM_VERSION = 1
#: Default covariance regulariser (tangent units squared: 1 mm / 1 mrad standard deviation).
DEFAULT_REG = 1e-6
#: Default step of :meth:`TPHSMM.reproduce`, seconds: the paper's 100 Hz demonstrations.
DEFAULT_DT = 0.01

#: E-step structures: a left-to-right chain (HMM forward-backward) or an unordered mixture.
TOPOLOGIES = ("left-to-right", "mixture")

_STARVED = 1e-10  # a component with a total responsibility below this (in samples) is frozen
_INIT_KARCHER_ITER = 50  # Karcher iterations of the time-based initialisation (to convergence)
_INIT_KARCHER_TOL = 1e-12
_ROT_TOL = 1e-6  # tolerance of the rotation check of frame matrices


class TPHSMMWarning(UserWarning):
    """Something in the fitted TP-HSMM deserves attention (unvisited component, no convergence)."""


# ---------------------------------------------------------------------------------------------
# Batched kernels: all frames p, components k, samples n at once
# ---------------------------------------------------------------------------------------------
def _batch_log(
    manifold: Manifold, mu: np.ndarray, X: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """``Log_{mu[p, k]}(X[p, k, :, n])`` for all p, k, n -> (P, K, tdim, N).

    ``mu`` (P, K, dim); ``X`` (P, K, dim, N), or (P, 1, dim, N) for the same samples for every
    component. Equal to ``manifold.log`` (tested); samples are the last, contiguous axis so that
    the arithmetic streams and the sums over samples are matrix products.
    """
    P, K = mu.shape[:2]
    if out is None:
        out = np.empty((P, K, manifold.tdim, X.shape[-1]))
    if isinstance(manifold, Euclidean):
        np.subtract(X, mu[:, :, :, None], out=out)
    elif isinstance(manifold, Sphere3):
        # Log_q(x) = rotvec(x * q^-1) = 2 atan2(|v|, |w|) / |v| * sign(w) v  with (w, v) = x * q^-1:
        # the shorter of +-(x * q^-1); the products for all pairs as one matrix product
        r = quat_right_matrix(quat_conj(mu)) @ X  # (P, K, 4, N)
        w, v = r[:, :, 0], r[:, :, 1:]
        s = np.sqrt(np.einsum("pkin,pkin->pkn", v, v))
        f = np.arctan2(s, np.abs(w))
        f *= 2.0
        f /= np.maximum(s, 1e-300)  # exact for small s too: atan2(s, w) = s / w to rounding
        np.copysign(f, w, out=f)
        np.multiply(v, f[:, :, None, :], out=out)
    elif isinstance(manifold, Product):
        p0 = t0 = 0
        for part in manifold.parts:
            p1, t1 = p0 + part.dim, t0 + part.tdim
            _batch_log(part, mu[..., p0:p1], X[:, :, p0:p1], out=out[:, :, t0:t1])
            p0, t0 = p1, t1
    else:  # any other manifold: its own (broadcasting) Log
        E = manifold.log(mu[:, :, None, :], np.swapaxes(X, -1, -2))  # (P, K, N, tdim)
        out[...] = np.swapaxes(E, -1, -2)
    return out


def _log_gauss(E: np.ndarray, covs: np.ndarray, reg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``log N(e | 0, Sigma)`` for tangent vectors E (P, K, d, N), covs (P, K, d, d) -> (P, K, N).

    Also returns ``tr(diag(reg) Sigma^-1)`` (P, K), the regulariser's penalty term.
    """
    try:
        L = np.linalg.cholesky(covs)
    except np.linalg.LinAlgError:
        bad = [
            (p, k)
            for p in range(covs.shape[0])
            for k in range(covs.shape[1])
            if np.linalg.eigvalsh(covs[p, k]).min() <= 0
        ]
        raise ValueError(
            f"TP-HSMM: covariance of (frame, component) {bad[:5]} is not positive definite; "
            "increase `reg`"
        ) from None
    Linv = np.linalg.inv(L)
    Z = Linv @ E
    np.square(Z, out=Z)
    maha = Z.sum(axis=2)
    logdet = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)  # (P, K)
    trace = ((Linv * Linv).sum(axis=-2) * reg).sum(axis=-1)  # diag(Sigma^-1) = col norms of L^-1
    return -0.5 * ((E.shape[2] * LOG2PI) + logdet[:, :, None] + maha), trace


def _logsumexp0(a: np.ndarray) -> np.ndarray:
    """log-sum-exp over axis 0 of (K, N) (finite maxima assumed)."""
    m = a.max(axis=0)
    return m + np.log(np.exp(a - m).sum(axis=0))


@numba.njit(cache=True)
def _lae(a: float, b: float) -> float:  # pragma: no cover - numba
    """log(exp(a) + exp(b)), exact for -inf arguments."""
    # a difference beyond 40 changes the result by less than exp(-40): below its rounding.
    # "not (d > -40)" is also true for d = -inf and for NaN (-inf - -inf): both are -inf cases.
    if a >= b:
        d = b - a
        if not d > -40.0:
            return a
        return a + np.log1p(np.exp(d))
    d = a - b
    if not d > -40.0:
        return b
    return b + np.log1p(np.exp(d))


@numba.njit(cache=True)
def _chain_window(lb, log_stay, log_adv, D, gamma, stays):  # pragma: no cover - numba
    """Forward-backward of one demonstration on the chain, in window coordinates (log space).

    ``lb`` (K, L): ``lb[k, j] = log b_k(xi_{k D + j})``, the emissions of component k on the
    only steps it can occupy, ``k D .. k D + L - 1`` of a demonstration of ``T = L + (K-1) D``
    steps (the other components need D steps each). Writes the posteriors of those steps into
    ``gamma`` (K, L), adds the expected extra steps to ``stays`` (K,) and returns ``log Z``.

    Recursions (see :func:`_chain_forward_backward`) with window index ``j = t - k D``: entry
    steps of k are ``e = 0 .. L - D`` (``s = k D + e``), the block "first D steps done" ends
    at ``j = e + D - 1``; leaving k - 1 at its window index ``e + D - 1`` enters k at ``e``.
    """
    K, L = lb.shape
    ninf = -np.inf
    Se = L - D + 1  # entry positions of every component
    Wb = np.zeros((K, Se))  # block sums Wb[k, e] = sum_{i<D} lb[k, e + i]
    for k in range(K):
        for e in range(Se):
            acc = 0.0
            for i in range(D):
                acc += lb[k, e + i]
            Wb[k, e] = acc
    R = np.full((K, L), ninf)
    enter = np.full((K, Se), ninf)
    enter[0, 0] = 0.0
    for k in range(K):
        for j in range(D - 1, L):
            e = j - D + 1
            if k > 0:
                enter[k, e] = R[k - 1, e + D - 1] + log_adv[k - 1]
            v = enter[k, e] + Wb[k, e]
            if j > D - 1:
                v = _lae(v, R[k, j - 1] + log_stay[k] + lb[k, j])
            R[k, j] = v
    G = np.full((K, L), ninf)
    H = np.full((K, Se), ninf)  # H[k, e] = log p(xi_s..T-1 | enter k at s = k D + e)
    G[K - 1, L - 1] = 0.0
    for k in range(K - 1, -1, -1):
        for j in range(L - 1, D - 2, -1):
            if k < K - 1 or j < L - 1:
                v = ninf
                if j < L - 1:
                    v = log_stay[k] + lb[k, j + 1] + G[k, j + 1]
                if k < K - 1:
                    v = _lae(v, log_adv[k] + H[k + 1, j + 1 - D])
                G[k, j] = v
            H[k, j - D + 1] = Wb[k, j - D + 1] + G[k, j]
    logz = R[K - 1, L - 1]
    ent = np.empty(Se)
    for k in range(K):
        for j in range(D - 1, L):  # "first D steps done": exp(R + G - log Z)
            gamma[k, j] = np.exp(R[k, j] + G[k, j] - logz)
            if j < L - 1:
                stays[k] += np.exp(R[k, j] + log_stay[k] + lb[k, j + 1] + G[k, j + 1] - logz)
        for j in range(D - 1):
            gamma[k, j] = 0.0
        if D > 1:  # the first D - 1 steps of a visit entered at e: add V_e(k) for j = e..e+D-2
            for e in range(Se):
                ent[e] = np.exp(enter[k, e] + H[k, e] - logz)
            acc = 0.0
            for j in range(L - 1):
                if j <= L - D:
                    acc += ent[j]
                if j - D + 1 >= 0:
                    acc -= ent[j - D + 1]
                gamma[k, j] += max(acc, 0.0)
    return logz


@numba.njit(cache=True)
def _chain_estep(log_b, wb, d_min, log_stay, log_adv, gamma):  # pragma: no cover - numba
    """The chain's E-step for all demonstrations at once, on the windows of the fit.

    ``log_b`` (K, n): emissions on the concatenated windows, demonstration m on columns
    ``wb[m] .. wb[m+1] - 1`` (``wb[m+1] - wb[m] = T_m - (K-1) d_m``); posteriors into ``gamma``
    (K, n). Returns the log-likelihood (sum of the demonstrations' ``log Z``) and the expected
    extra steps (K,).
    """
    K = log_b.shape[0]
    stays = np.zeros(K)
    ll = 0.0
    for m in range(len(d_min)):
        a, b = wb[m], wb[m + 1]
        lb = np.ascontiguousarray(log_b[:, a:b])
        g = np.empty((K, b - a))
        ll += _chain_window(lb, log_stay, log_adv, d_min[m], g, stays)
        gamma[:, a:b] = g
    return ll, stays


def _chain_forward_backward(
    logb: np.ndarray, log_stay: np.ndarray, log_adv: np.ndarray, d_min: int
) -> tuple[np.ndarray, float, np.ndarray]:
    """Forward-backward of the left-to-right chain 0 -> 1 -> .. -> K-1, in log space.

    ``logb`` (T, K): log emissions ``log b_k(xi_t)`` of one demonstration. Every visit of
    component k lasts at least ``d_min`` steps, then continues one more step with probability
    ``a_kk = exp(log_stay[k])`` or moves on to k + 1 with ``exp(log_adv[k])``. The chain starts
    in component 0 at the first step and ends in K-1 at the last (needs ``T >= K d_min``).

    Forward ``R_t(k)``: joint log-probability of ``xi_0..t`` and "in k at t, its first d_min
    steps done"; backward ``G_t(k)``: of ``xi_t+1..T-1`` given that. With the entry
    posteriors ``V_s(k) = P(enter k at s | xi)``, the posterior of being in k at t is
    ``exp(R_t + G_t - log Z) + sum_{s=t-d_min+2..t} V_s(k)``. Cost O(T K d_min) additions and
    O(T K) log-add-exps, on the steps k can occupy only (:func:`_chain_window`, which
    :meth:`TPHSMM.fit` calls directly). Returns the posteriors (T, K; zero where k cannot be),
    ``log Z = log p(xi_0..T-1)`` and the expected numbers of extra steps (beyond ``d_min``) of
    each component: the M-step of ``a_kk`` divides them by themselves plus the one advance per
    demonstration.
    """
    logb = np.asarray(logb, dtype=float)
    T, K = logb.shape
    D = int(d_min)
    L = T - (K - 1) * D
    if D < 1 or L < D:
        raise ValueError(f"chain: {T} steps cannot pass {K} components of >= {D} steps each")
    j = np.arange(L)
    k = np.arange(K)[:, None]
    lb = np.ascontiguousarray(logb[k * D + j, k])
    g = np.empty((K, L))
    stays = np.zeros(K)
    logz = _chain_window(lb, np.asarray(log_stay, float), np.asarray(log_adv, float), D, g, stays)
    gamma = np.zeros((T, K))
    gamma[k * D + j, k] = g
    return gamma, float(logz), stays


# ---------------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------------
def _frame_spec(manifold: Manifold) -> tuple[int | None, int | None, bool]:
    """(length of b or None if unused, size of A or None if unknown, A must be a rotation)."""
    if isinstance(manifold, Euclidean):
        return manifold.dim, manifold.dim, False
    if isinstance(manifold, Sphere3):
        return None, 3, True
    if isinstance(manifold, Product):
        specs = [_frame_spec(m) for m in manifold.parts]
        sizes = {s[1] for s in specs}
        bs = {s[0] for s in specs if s[0] is not None}
        if len(sizes) != 1 or len(bs) > 1:
            raise ValueError(f"frames are not defined on {manifold} (factors need different A)")
        return (bs.pop() if bs else None), sizes.pop(), any(s[2] for s in specs)
    return None, None, False


def _check_frames(manifold: Manifold, frames: Any, where: str, n_frames: int | None) -> list:
    if isinstance(frames, Frame) or not isinstance(frames, Sequence):
        raise ValueError(f"{where}: expected a list of Frame (one per task frame), got {frames!r}")
    frames = list(frames)
    if n_frames is not None and len(frames) != n_frames:
        raise ValueError(f"{where}: {len(frames)} frames given, expected {n_frames}")
    if not frames:
        raise ValueError(f"{where}: no frames given (a TP-HSMM needs at least one frame)")
    nb, na, rot = _frame_spec(manifold)
    for p, fr in enumerate(frames):
        if not isinstance(fr, Frame):
            raise ValueError(f"{where}, frame {p}: expected an lfd.frames.Frame, got {type(fr)}")
        if na is not None and fr.A.shape != (na, na):
            raise ValueError(
                f"{where}, frame {p}: A has shape {fr.A.shape}, expected ({na}, {na}) on {manifold}"
            )
        if nb is not None and fr.b.shape != (nb,):
            raise ValueError(
                f"{where}, frame {p}: b has shape {fr.b.shape}, expected ({nb},) on {manifold}"
            )
        if rot:
            err = np.abs(fr.A.T @ fr.A - np.eye(na)).max()
            if err > _ROT_TOL or np.linalg.det(fr.A) < 0:
                raise ValueError(
                    f"{where}, frame {p}: A is not a rotation matrix (|A^T A - I| = {err:.2g}, "
                    f"det = {np.linalg.det(fr.A):.6g}); on {manifold} frames are rigid"
                )
    return frames


def _as_float_vector(value: Any, n: int, name: str, manifold: Manifold) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,):
        raise ValueError(
            f"{name}: expected a scalar or {n} values (one per tangent dimension of {manifold}), "
            f"got shape {v.shape}"
        )
    return v


def _length_dims(manifold: Manifold) -> np.ndarray:
    """Which tangent dimensions of ``manifold`` are lengths (R^n) and which rotations (S^3)."""
    if isinstance(manifold, Euclidean):
        return np.ones(manifold.tdim, dtype=bool)
    if isinstance(manifold, Sphere3):
        return np.zeros(manifold.tdim, dtype=bool)
    if isinstance(manifold, Product):
        return np.concatenate([_length_dims(m) for m in manifold.parts])
    raise ValueError(f"scale: the length dimensions of {manifold} are unknown; use scale=1")


def _check_scale(scale: Any) -> float:
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise ValueError(
            f"scale must be a positive number (units per metre), got {scale!r}"
        ) from None
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be positive and finite (units per metre), got {scale!r}")
    return scale


def _param_array(value: Any, shape: tuple, name: str) -> np.ndarray:
    """``value`` as a finite float array of ``shape``, or a one-line error naming ``name``."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric array ({e})") from None
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"{name}: NaN or infinite value at index {idx}")
    return a


def _probabilities(value: Any, shape: tuple, name: str, *, normalised: bool) -> np.ndarray:
    """Probabilities in [0, 1] (summing to 1 if ``normalised``), or an error naming ``name``."""
    a = _param_array(value, shape, name)
    if ((a < 0) | (a > 1)).any():
        idx = tuple(int(i) for i in np.argwhere((a < 0) | (a > 1))[0])
        raise ValueError(f"{name}: probabilities must be in [0, 1], got {a[idx]!r} at {idx}")
    if normalised and abs(a.sum() - 1.0) > 1e-6:
        raise ValueError(f"{name}: must sum to 1, got {a.sum():.6g}")
    return a


@dataclass(frozen=True)
class Reproduction:
    """A reference trajectory for new frames (:meth:`TPHSMM.reproduce`).

    Attributes
    ----------
    states : (T,) int, the most likely component sequence ``s*`` of eq. 2 (0-based).
    pos : (T, dim) the reference points: positions on R^n, poses ``[x, y, z, qw, qx, qy, qz]``
        on R^3 x S^3 (the LQT's ``y*``).
    vel, acc : (T, tdim) the reference velocities and accelerations (world-frame twists and
        their derivatives on R^3 x S^3).
    means, covs : (K, dim), (K, d, d) the global GMM of the frames (the Gaussians tracked).
    """

    states: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    means: np.ndarray
    covs: np.ndarray

    @property
    def segments(self) -> list[tuple[int, int, int]]:
        """Run-length encoding of ``states``: ``[(component, start, length), ...]``."""
        return segments(self.states)


def _manifold_from_name(name: str) -> Manifold:
    """Rebuild a manifold from its ``name`` (``R^n``, ``S^3`` and products of them)."""
    parts = []
    for token in name.split(" x "):
        token = token.strip()
        if token == "S^3":
            parts.append(Sphere3())
        elif token.startswith("R^") and token[2:].isdigit():
            parts.append(Euclidean(int(token[2:])))
        else:
            raise FormatError(f"unknown manifold {name!r} in a TP-HSMM archive")
    if name == R3S3.name:
        return R3S3
    return parts[0] if len(parts) == 1 else Product(parts)


# ---------------------------------------------------------------------------------------------
# The pieces of EM (TPHSMM.fit)
# ---------------------------------------------------------------------------------------------
@dataclass
class _EMData:
    """What EM sees, fixed during the fit.

    ``X`` (P, dim, N): the local observations of eq. 1, all demonstrations concatenated (demo
    m on columns ``bounds[m] .. bounds[m+1] - 1``). ``Xk`` (P, K, dim, n): for the chain, the
    samples component k can explain (``idx`` (K, n) their columns, ``wb`` the start of each
    demonstration's window, ``d_min`` / ``d_arr`` the minimum stays); for the mixture
    ``X[:, None]`` (every sample, ``n = N``). ``c_reg = N / K`` is the covariance prior's weight.
    """

    X: np.ndarray
    Xk: np.ndarray
    idx: np.ndarray | None
    wb: np.ndarray | None
    d_min: list[int]
    d_arr: np.ndarray | None
    lengths: list[int]
    bounds: np.ndarray
    N: int
    M: int
    chain: bool
    euclid: bool
    c_reg: float


@dataclass
class _EMParams:
    """The parameters EM iterates on: local means ``mu`` (P, K, dim) and covariances ``covs``
    (P, K, d, d) of eq. 1, mixing weights ``priors`` (K,), the chain's stay probabilities
    ``stay`` (K,), and ``E`` (P, K, d, n), the tangent vectors ``Log_mu(xi^(p))`` of the samples
    at the current means (the M-step updates it in place)."""

    mu: np.ndarray
    covs: np.ndarray
    priors: np.ndarray
    stay: np.ndarray
    E: np.ndarray


# ---------------------------------------------------------------------------------------------
class TPHSMM:
    """Task-parameterized HSMM (paper eq. 1) on a manifold, learned by EM in log space.

    Parameters
    ----------
    n_components : K, the number of components (paper Table I: 7 to 24).
    manifold : points of the demonstrations; :data:`lfd.manifolds.R3S3` (poses
        ``[x, y, z, qw, qx, qy, qz]``) by default, ``Euclidean(n)`` for teaching and ablations.
    reg : the covariance regulariser, tangent units squared (m^2, rad^2), scalar or (tdim,):
        a component of average occupancy gets ``Sigma = S + reg`` (MAP; module docstring).
        Given in metres whatever ``scale``; the attribute :attr:`reg` holds it in data units.
    scale : units of the data's lengths per metre (1: metres, the default; 1000: millimetres).
        The defaults are tuned for metres: ``reg`` is multiplied by ``scale^2`` on the length
        dimensions (the R^n factors; rotations stay in rad^2), and :meth:`reproduce` divides
        the LQT's default control weight by ``scale^2`` (:func:`lfd.lqt.default_r`), so that
        the same data in other units gives the same model and reference, in those units.
    max_iter, tol : EM stops after ``max_iter`` iterations or when the relative change of the
        (penalised) log-likelihood drops below ``tol``.
    min_duration_std : floor of the duration standard deviations ``sigma_k^D`` (steps).
    trans_prior : pseudo-count added to every h != k transition and every initial state
        (0: undemonstrated transitions are impossible, as in pbdlib).
    karcher_iter : Karcher (Log/Exp) steps for the means per EM iteration, warm-started at the
        previous mean (exact in one step on R^n; EM's iterations complete it on manifolds).
    topology : ``"left-to-right"`` (E-step by forward-backward on the chain of components) or
        ``"mixture"`` (pbdlib's TP-GMM E-step); see the module docstring.
    min_stay : left-to-right only: every demonstration m spends at least
        ``max(1, floor(min_stay * T_m / K))`` steps in every component (0 < min_stay <= 1 of
        the time-based segment length; 0 allows single-step visits).

    Fitted attributes (paper symbols)
    ---------------------------------
    priors : (K,) mixing weights ``pi_k`` of eq. 1 (shared by all frames), ``N_k / N``.
    local_means : (P, K, dim) ``mu_k^(p)``; local_covs : (P, K, d, d) ``Sigma_k^(p)``.
    log_pi : (K,) log initial distribution of the HSMM (eq. 2).
    log_trans : (K, K) ``log a_hk``, ``-inf`` on the diagonal and for impossible transitions.
    dur_mean, dur_std : (K,) ``mu_k^D``, ``sigma_k^D`` in steps.
    responsibilities : list of (T_m, K) arrays ``p_{t,k}`` (eq. 6), rows sum to 1.
    log_likelihood_history : the penalised log-likelihood EM increases, one entry per E-step
        (the first: the time-based initialisation; the last: the returned model).
    n_iter, converged : EM iterations run, and whether ``tol`` was reached.
    visited : (K,) bool, whether component k is the most likely state somewhere.
    stay : (K,) the chain's stay probabilities ``a_kk`` (None for the mixture; None in files
        written before they were stored), used to warm-start another fit.
    warm_started : whether EM started from another model (``fit(..., init=...)``).

    A model from :meth:`from_params` has the parameters above, no responsibilities (``[]``),
    an empty ``log_likelihood_history``, ``n_iter = 0``, ``stay = None`` and every component
    ``visited``.
    """

    def __init__(
        self,
        n_components: int,
        manifold: Manifold = R3S3,
        *,
        reg: float | Sequence[float] | np.ndarray = DEFAULT_REG,
        max_iter: int = 100,
        tol: float = 1e-5,
        min_duration_std: float = 1.0,
        trans_prior: float = 0.0,
        karcher_iter: int = 1,
        topology: str = "left-to-right",
        min_stay: float = 0.5,
        scale: float = 1.0,
    ):
        if isinstance(n_components, bool) or int(n_components) != n_components or n_components < 1:
            raise ValueError(f"n_components must be a positive integer, got {n_components!r}")
        if not isinstance(manifold, Manifold):
            raise ValueError(f"manifold must be an lfd.manifolds.Manifold, got {manifold!r}")
        self.n_components = int(n_components)
        self.manifold = manifold
        self.reg = _as_float_vector(reg, manifold.tdim, "reg", manifold)
        self.scale = _check_scale(scale)
        if self.scale != 1.0:  # reg is given in metres; the data (and the fit) use `scale`
            self.reg = np.where(_length_dims(manifold), self.reg * self.scale**2, self.reg)
        if not (np.isfinite(self.reg).all() and (self.reg > 0).all()):
            raise ValueError(
                f"reg must be positive and finite (it keeps covariances invertible), got {self.reg}"
            )
        if int(max_iter) != max_iter or max_iter < 1:
            raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
        if not (np.isfinite(tol) and tol >= 0):
            raise ValueError(f"tol must be >= 0, got {tol!r}")
        if not (np.isfinite(min_duration_std) and min_duration_std > 0):
            raise ValueError(f"min_duration_std must be > 0 (steps), got {min_duration_std!r}")
        if not (np.isfinite(trans_prior) and trans_prior >= 0):
            raise ValueError(f"trans_prior must be >= 0, got {trans_prior!r}")
        if int(karcher_iter) != karcher_iter or karcher_iter < 1:
            raise ValueError(f"karcher_iter must be a positive integer, got {karcher_iter!r}")
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.min_duration_std = float(min_duration_std)
        self.trans_prior = float(trans_prior)
        self.karcher_iter = int(karcher_iter)
        if topology not in TOPOLOGIES:
            raise ValueError(f"topology must be one of {TOPOLOGIES}, got {topology!r}")
        self.topology = topology
        if not (np.isfinite(min_stay) and 0 <= min_stay <= 1):
            raise ValueError(
                f"min_stay must be in [0, 1] (a fraction of T_m / K), got {min_stay!r}"
            )
        self.min_stay = float(min_stay)
        self._fitted = False

    # ----------------------------------------------------------------------------------------
    @property
    def is_fitted(self) -> bool:
        return self._fitted

    @property
    def n_frames(self) -> int:
        self._require_fitted()
        return self.local_means.shape[0]

    @property
    def state_sequences(self) -> list[np.ndarray]:
        """Most likely component per step of each demonstration, ``argmax_k p_{t,k}``."""
        self._require_fitted()
        return [r.argmax(axis=1) for r in self.responsibilities]

    def _require_fitted(self) -> None:
        if not self._fitted:
            raise RuntimeError("this TPHSMM is not fitted yet: call fit(data, frames) first")

    def __repr__(self) -> str:
        state = f"P={self.local_means.shape[0]}, fitted" if self._fitted else "not fitted"
        return f"TPHSMM(K={self.n_components}, manifold={self.manifold}, {state})"

    # ----------------------------------------------------------------------------------------
    def _check_data(self, data: Any, frames: Any) -> tuple[list[np.ndarray], list[list[Frame]]]:
        man, K = self.manifold, self.n_components
        if isinstance(data, np.ndarray) and data.ndim == 2:
            raise ValueError(
                "data: expected a list of demonstrations, each (T_m, dim); got one "
                f"2-D array {data.shape} (wrap a single demonstration in a list)"
            )
        data = list(data)
        if not data:
            raise ValueError("data: no demonstrations given")
        if isinstance(frames, np.ndarray) or not isinstance(frames, Sequence):
            raise ValueError("frames: expected a list (one per demonstration) of lists of Frame")
        if len(frames) != len(data):
            raise ValueError(
                f"frames: {len(frames)} frame lists given for {len(data)} demonstrations "
                "(one list of P frames per demonstration)"
            )
        demos = []
        dims = []
        for m, x in enumerate(data):
            try:
                x = np.asarray(x, dtype=float)
            except (TypeError, ValueError) as e:
                raise ValueError(f"demo {m}: not a numeric array ({e})") from None
            if x.ndim != 2:
                raise ValueError(
                    f"demo {m}: expected an array of shape (T, {man.dim}) on {man}, "
                    f"got shape {x.shape}"
                )
            dims.append(x.shape[1])
            if x.shape[1] != man.dim:
                others = (
                    f" (demo 0 has dimension {dims[0]})" if m > 0 and dims[0] != x.shape[1] else ""
                )
                raise ValueError(
                    f"demo {m}: points of dimension {x.shape[1]}{others}, expected "
                    f"{man.dim} for {man}"
                )
            demos.append(man.check(x, f"demo {m}"))
        n = sum(len(x) for x in demos)
        if n < K:
            raise ValueError(f"{n} samples for {K} components: need at least one per component")
        for m, x in enumerate(demos):
            if len(x) < K:
                raise ValueError(
                    f"demo {m}: {len(x)} samples for {K} components (the time-based "
                    "initialisation cuts every demonstration into K segments)"
                )
        n_frames = None
        frame_lists = []
        for m, fr in enumerate(frames):
            fr = _check_frames(man, fr, f"frames of demo {m}", n_frames)
            n_frames = len(fr)
            frame_lists.append(fr)
        return demos, frame_lists

    # ----------------------------------------------------------------------------------------
    def fit(
        self,
        data: Sequence[np.ndarray],
        frames: Sequence[Sequence[Frame]],
        *,
        init: TPHSMM | None = None,
    ) -> TPHSMM:
        """Learn the TP-HSMM from M demonstrations seen from P frames (paper Sec. III-A, eq. 1).

        ``data``: M arrays (T_m, dim) of world-frame points; ``frames``: M lists of P
        :class:`~lfd.frames.Frame` (the task parameters of each demonstration, constant within
        it). ``init``: a fitted TPHSMM (same K, manifold and number of frames) whose local
        Gaussians, mixing weights and (chain) stay probabilities start EM instead of the
        time-based initialisation (a warm start, module docstring). Returns ``self``.

        The steps, each its own method: :meth:`_em_data` (the local observations and the
        windows of the chain), :meth:`_initial_params` or :meth:`_warm_params` (the start of
        EM), then :meth:`_e_step` and :meth:`_m_step` in turn until :meth:`_em_converged` or
        ``max_iter``, and :meth:`_fit_hsmm` (transitions, durations) on the result.
        """
        demos, frame_lists = self._check_data(data, frames)
        if init is not None:
            self._check_init(init, len(frame_lists[0]))
        em = self._em_data(demos, frame_lists)
        params = self._initial_params(em) if init is None else self._warm_params(em, init)

        history: list[float] = []
        converged = False
        n_iter = 0
        while True:
            ll, penalty, gw, stays = self._e_step(em, params)
            # the objective EM increases: log-likelihood + log prior of the covariances
            history.append(ll - penalty)
            if self._em_converged(history):
                converged = True
                break
            if n_iter >= self.max_iter:
                break
            n_iter += 1
            params = self._m_step(em, params, gw, stays)
        if not converged:
            warnings.warn(
                f"TPHSMM.fit: EM did not converge in {self.max_iter} iterations (relative change "
                f"{abs(history[-1] - history[-2]) / abs(history[-2]):.2g} > tol {self.tol:g})",
                TPHSMMWarning,
                stacklevel=2,
            )

        self.priors = params.priors
        self.local_means = params.mu
        self.local_covs = params.covs
        self.log_likelihood_history = np.array(history)
        self.n_iter = n_iter
        self.converged = converged
        self.stay = params.stay if em.chain else None
        self.warm_started = init is not None
        self.responsibilities = self._responsibilities(em, gw)
        self._fit_hsmm()
        self._fitted = True
        return self

    def _em_data(self, demos: list[np.ndarray], frame_lists: list[list[Frame]]) -> _EMData:
        """What EM sees: the local observations ``xi_t^(p) = A^(p)^-1 (xi_t - b^(p))`` of eq. 1
        and, for the chain, the steps every component can occupy (:class:`_EMData`)."""
        man, K = self.manifold, self.n_components
        P = len(frame_lists[0])
        lengths = [len(x) for x in demos]
        bounds = np.concatenate([[0], np.cumsum(lengths)])
        N = int(bounds[-1])
        chain = self.topology == "left-to-right"

        # local observations xi_t^(p) = A^(p)^-1 (xi_t - b^(p)), stacked: X (P, dim, N)
        X = np.empty((P, man.dim, N))
        for m, (x, frs) in enumerate(zip(demos, frame_lists, strict=True)):
            for p, fr in enumerate(frs):
                X[p, :, bounds[m] : bounds[m + 1]] = man.to_local(fr.b, fr.A, x).T

        # the samples each component can explain: all of them for the mixture; for the chain the
        # steps k d_m .. T_m - (K - 1 - k) d_m - 1 of demo m (the others need d_m steps each):
        # idx (K, n), the same n for every k, and Xk (P, K | 1, dim, n)
        d_min = [max(1, int(self.min_stay * T / K)) if chain else 1 for T in lengths]
        if chain:
            idx = np.stack(
                [
                    np.concatenate(
                        [bounds[m] + k * d + np.arange(T - (K - 1) * d)
                         for m, (T, d) in enumerate(zip(lengths, d_min, strict=True))]
                    )
                    for k in range(K)
                ]
            )  # fmt: skip
            Xk = np.ascontiguousarray(np.moveaxis(X[:, :, idx], 2, 1))
            wb = np.concatenate([[0], np.cumsum([T - (K - 1) * d for T, d in
                                                 zip(lengths, d_min, strict=True)])])
            d_arr = np.array(d_min, dtype=np.int64)
        else:
            idx = wb = d_arr = None
            Xk = X[:, None]
        return _EMData(
            X=X,
            Xk=Xk,
            idx=idx,
            wb=wb,
            d_min=d_min,
            d_arr=d_arr,
            lengths=lengths,
            bounds=bounds,
            N=N,
            M=len(lengths),
            chain=chain,
            euclid=isinstance(man, Euclidean),
            c_reg=N / K,  # prior weight: a component of average occupancy gets exactly `reg`
        )

    def _initial_params(self, em: _EMData) -> _EMParams:
        """The time-based initialisation: every demonstration cut into K segments of equal
        duration; each segment's Karcher mean and scatter per frame (eq. 1's local Gaussians),
        its share of the samples (``pi_k``) and, for the chain, ``a_kk`` from its length."""
        man, K, N, X = self.manifold, self.n_components, em.N, em.X
        P = X.shape[0]
        E = np.empty((P, K, man.tdim, em.Xk.shape[-1]))
        gamma = np.zeros((K, N))
        labels = np.concatenate([(np.arange(T) * K) // T for T in em.lengths])
        gamma[labels, np.arange(N)] = 1.0
        Nk = gamma.sum(axis=1)
        # the segments' Karcher means and scatters on the segments' samples only (the
        # other samples of the windows have weight 0): sidx (K, ns), padded with weight 0
        seg = [np.flatnonzero(labels == k) for k in range(K)]
        ns = max(len(sk) for sk in seg)
        sidx = np.stack([np.pad(sk, (0, ns - len(sk)), mode="edge") for sk in seg])
        Ws = np.zeros((K, ns))
        for k, sk in enumerate(seg):
            Ws[k, : len(sk)] = 1.0 / Nk[k]
        Xs = np.ascontiguousarray(np.moveaxis(X[:, :, sidx], 2, 1))  # (P, K, dim, ns)
        Es = np.empty((P, K, man.tdim, ns))
        mid = np.array([sk[len(sk) // 2] for sk in seg])
        mu = np.swapaxes(X[:, :, mid], 1, 2).copy()  # (P, K, dim): a sample mid-segment
        for _ in range(1 if em.euclid else _INIT_KARCHER_ITER):
            _batch_log(man, mu, Xs, out=Es)
            delta = (Es @ Ws[None, :, :, None])[..., 0]
            mu = man.exp(mu, delta)
            if np.abs(delta).max() < _INIT_KARCHER_TOL:
                break
        _batch_log(man, mu, Xs, out=Es)
        covs = self._covariances(Es, Ws, em.c_reg / Nk)
        _batch_log(man, mu, em.Xk, out=E)  # on the windows, for the first E-step
        priors = Nk / N
        # left-to-right chain: a_kk from the mean extra steps (beyond d_m) of the segments
        extra = np.maximum(Nk - sum(em.d_min), 0.0)
        stay = extra / (extra + em.M)
        stay[-1] = 1.0
        return _EMParams(mu=mu, covs=covs, priors=priors, stay=stay, E=E)

    def _warm_params(self, em: _EMData, init: TPHSMM) -> _EMParams:
        """A warm start: EM goes on from the parameters of ``init`` (on the new data)."""
        man, K = self.manifold, self.n_components
        E = np.empty((em.X.shape[0], K, man.tdim, em.Xk.shape[-1]))
        mu = np.array(init.local_means, dtype=float)
        covs = np.array(init.local_covs, dtype=float)
        priors = np.array(init.priors, dtype=float)
        stay = self._init_stay(init, float(np.mean(em.d_min)))
        _batch_log(man, mu, em.Xk, out=E)
        return _EMParams(mu=mu, covs=covs, priors=priors, stay=stay, E=E)

    def _e_step(
        self, em: _EMData, params: _EMParams
    ) -> tuple[float, float, np.ndarray, np.ndarray | None]:
        """E-step: responsibilities ``p_tk`` under eq. 1's observation density
        ``log b_k(xi_t) = sum_p log N(xi_t^(p) | mu_k^(p), Sigma_k^(p))``.

        Returns the log-likelihood, the covariance prior's penalty ``N/(2K) sum tr(diag(reg)
        Sigma^-1)``, the posteriors (K, n) (on the chain's windows, or on all N samples for
        the mixture) and, for the chain, the expected extra steps of each component.
        """
        log_n, trace = _log_gauss(params.E, params.covs, self.reg)
        if em.chain:
            with np.errstate(divide="ignore"):
                log_stay, log_adv = np.log(params.stay), np.log1p(-params.stay)
            gw = np.empty((self.n_components, em.Xk.shape[-1]))
            ll, stays = _chain_estep(log_n.sum(axis=0), em.wb, em.d_arr, log_stay, log_adv, gw)
        else:  # mixture: log pi_k + log b_k, normalised with log-sum-exp over k
            log_joint = np.log(np.maximum(params.priors, np.finfo(float).tiny))[:, None]
            log_joint = log_joint + log_n.sum(axis=0)
            lse = _logsumexp0(log_joint)
            ll = float(lse.sum())
            gw = np.exp(log_joint - lse[None, :])
            stays = None
        return float(ll), 0.5 * em.c_reg * float(trace.sum()), gw, stays

    def _m_step(
        self, em: _EMData, params: _EMParams, gw: np.ndarray, stays: np.ndarray | None
    ) -> _EMParams:
        """M-step of eq. 1's parameters: mixing weights ``pi_k = N_k / N``, per-frame weighted
        Karcher means (warm-started at the previous mean, :attr:`karcher_iter` steps), MAP
        tangent covariances at the new means (:meth:`_covariances`) and, for the chain,
        ``a_kk`` = expected extra steps / (extra steps + one advance per demonstration). A
        component with (almost) no responsibility keeps its previous Gaussians."""
        man, K, N = self.manifold, self.n_components, em.N
        E, mu = params.E, params.mu
        Nk = gw.sum(axis=1)
        starved = Nk < _STARVED
        Nk_safe = np.maximum(Nk, _STARVED)
        W = gw / Nk_safe[:, None]
        for _ in range(1 if em.euclid else self.karcher_iter):
            delta = (E @ W[None, :, :, None])[..., 0]
            delta[:, starved] = 0.0
            mu = man.exp(mu, delta)
            _batch_log(man, mu, em.Xk, out=E)
        covs = self._covariances(E, W, em.c_reg / Nk_safe)
        covs[:, starved] = params.covs[:, starved]
        priors = Nk / N
        stay = params.stay
        if em.chain:
            stay = np.ones(K)
            stay[:-1] = stays[:-1] / (stays[:-1] + em.M)
        return _EMParams(mu=mu, covs=covs, priors=priors, stay=stay, E=E)

    def _em_converged(self, history: list[float]) -> bool:
        """Convergence: the relative change of the penalised log-likelihood is below ``tol``."""
        if len(history) < 2:
            return False
        change = abs(history[-1] - history[-2])
        return change <= self.tol * max(abs(history[-2]), np.finfo(float).tiny)

    def _responsibilities(self, em: _EMData, gw: np.ndarray) -> list[np.ndarray]:
        """The last E-step's posteriors as one (T_m, K) array per demonstration (for the chain:
        back from the windows to all steps, zero where k cannot be)."""
        K = self.n_components
        if em.chain:
            gamma = np.zeros((K, em.N))
            gamma[np.arange(K)[:, None], em.idx] = gw
        else:
            gamma = gw
        b = em.bounds
        return [np.ascontiguousarray(gamma[:, b[m] : b[m + 1]].T) for m in range(em.M)]

    def _check_init(self, init: Any, P: int) -> None:
        """A warm start needs a fitted TPHSMM of the same size, manifold and frames."""
        if not isinstance(init, TPHSMM):
            raise ValueError(f"init: expected a fitted TPHSMM, got {type(init).__name__}")
        if not init.is_fitted:
            raise ValueError("init: the TPHSMM to warm-start from is not fitted")
        if init.n_components != self.n_components:
            raise ValueError(
                f"init: the model has {init.n_components} components, this one "
                f"{self.n_components}"
            )
        if init.manifold != self.manifold:
            raise ValueError(f"init: the model is on {init.manifold}, this one on {self.manifold}")
        if init.n_frames != P:
            raise ValueError(f"init: the model has {init.n_frames} frames, the data {P}")

    def _init_stay(self, init: TPHSMM, d_mean: float) -> np.ndarray:
        """Stay probabilities ``a_kk`` to warm-start the chain from: those ``init`` learned,
        or (a mixture model, or one loaded from a file without them) those of geometric extra
        steps with the mean of its run lengths beyond the minimum stay."""
        stay = getattr(init, "stay", None)
        if stay is None or init.topology != self.topology:
            extra = np.maximum(np.asarray(init.dur_mean, dtype=float) - d_mean, 0.0)
            stay = extra / (extra + 1.0)
        stay = np.array(stay, dtype=float)
        stay[-1] = 1.0
        return stay

    def _covariances(self, E: np.ndarray, W: np.ndarray, reg_scale: np.ndarray) -> np.ndarray:
        """M-step covariances (P, K, d, d): ``sum_t w_tk e e^T + (N / (K N_k)) diag(reg)``.

        ``e = Log_mu(xi_t)`` at the new means, ``w_tk = p_tk / N_k``; ``reg_scale`` (K,) is
        ``N / (K N_k)``.
        """
        C = (E * W[None, :, None, :]) @ np.swapaxes(E, -1, -2)
        C = 0.5 * (C + np.swapaxes(C, -1, -2))
        idx = np.arange(C.shape[-1])
        C[..., idx, idx] += reg_scale[None, :, None] * self.reg
        return C

    def _fit_hsmm(self) -> None:
        """Transitions, initial distribution and durations from the state sequences (pbdlib)."""
        K = self.n_components
        counts = np.zeros((K, K))
        init = np.zeros(K)
        runs: list[list[int]] = [[] for _ in range(K)]
        for s in (r.argmax(axis=1) for r in self.responsibilities):
            change = np.flatnonzero(np.diff(s)) + 1
            starts = np.concatenate([[0], change])
            run_len = np.diff(np.concatenate([starts, [len(s)]]))
            run_state = s[starts]
            init[run_state[0]] += 1.0
            np.add.at(counts, (run_state[:-1], run_state[1:]), 1.0)
            for k, d in zip(run_state, run_len, strict=True):
                runs[k].append(int(d))

        off = 1.0 - np.eye(K)
        counts = counts * off + self.trans_prior * off
        rows = counts.sum(axis=1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.log_trans = np.where(rows > 0, np.log(counts) - np.log(rows), -np.inf)
            init = init + self.trans_prior
            self.log_pi = np.log(init) - np.log(init.sum())

        self.visited = np.array([len(r) > 0 for r in runs])
        all_runs = np.concatenate([np.asarray(r, dtype=float) for r in runs])
        self.dur_mean = np.array([np.mean(r) if r else all_runs.mean() for r in runs])
        std = np.array([np.std(r) if r else all_runs.std() for r in runs])
        self.dur_std = np.maximum(std, self.min_duration_std)
        if not self.visited.all():
            missing = np.flatnonzero(~self.visited).tolist()
            reach = "unreachable" if self.trans_prior == 0 else "reachable only by trans_prior"
            warnings.warn(
                f"TPHSMM: component(s) {missing} of {K} are never the most likely state of any "
                f"demonstration (too many components for the data?); they are {reach}, and "
                "their durations are placeholders (mean and spread of all runs)",
                TPHSMMWarning,
                stacklevel=3,
            )

    # ----------------------------------------------------------------------------------------
    def global_gmm(self, frames: Sequence[Frame]) -> tuple[np.ndarray, np.ndarray]:
        """Global Gaussians ``(mu_hat_k, Sigma_hat_k)`` for the P frames of a new scene.

        Each component's local Gaussians are mapped to the world through their frame and
        multiplied (product of Gaussians, iterated with parallel transport on manifolds; paper
        Sec. V-B). Returns means (K, dim) and covariances (K, d, d).
        """
        self._require_fitted()
        frames = _check_frames(self.manifold, frames, "global_gmm", self.n_frames)
        return _global_gmm(self.manifold, frames, self.local_means, self.local_covs)

    def log_obs(self, x: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
        """Log observation densities ``log b_k(x_t) = log N(x_t | mu_k, Sigma_k)`` -> (N, K).

        ``x`` (N, dim) points, ``means`` (K, dim), ``covs`` (K, d, d), e.g. from
        :meth:`global_gmm` (the ``b_k`` of paper eq. 2). Same values as
        :func:`lfd.gaussians.logpdf`, computed with the batched kernel.
        """
        man = self.manifold
        x = man.check(np.atleast_2d(x), "x")
        means = man.check(np.asarray(means, dtype=float), "means")
        covs = np.asarray(covs, dtype=float)
        if means.ndim != 2 or covs.shape != (len(means), man.tdim, man.tdim):
            raise ValueError(
                f"log_obs: expected means (K, {man.dim}) and covs (K, {man.tdim}, "
                f"{man.tdim}), got {means.shape} and {covs.shape}"
            )
        E = _batch_log(man, means[None], x.T[None, None])
        return _log_gauss(E, covs[None], self.reg)[0][0].T

    # ----------------------------------------------------------------------------------------
    def reproduce(
        self,
        frames: Sequence[Frame],
        x0: np.ndarray,
        T: int,
        *,
        final: np.ndarray | None = None,
        dt: float = DEFAULT_DT,
        order: int = 2,
        r: float | None = None,
        max_duration: int | None = None,
        final_segment: str = "complete",
    ) -> Reproduction:
        """A reference trajectory of ``T`` steps from ``x0`` for new frames (paper Sec. III-B,
        V-B): the global GMM of ``frames`` (:meth:`global_gmm`), the most likely component
        sequence ``s*`` of eq. 2 (:func:`lfd.viterbi.hsmm_viterbi`) given the observation
        ``x0`` at step 1 and, optionally, the desired ``final`` observation at step ``T``
        (in between, the observation probability is 1), and the LQT of the Gaussians of
        ``s*`` from ``x0`` at rest (:func:`lfd.lqt.lqt` on R^n, :func:`lfd.lqt.lqt_pose` on
        R^3 x S^3).

        Parameters
        ----------
        frames : the P frames of the new situation.
        x0 : (dim,) the start point; final : (dim,) or None, the desired end point.
        T : the horizon in steps (of ``dt``; the durations are in the demonstrations' steps).
        dt, order, r : the LQT's step (s), integrator order (2: acceleration, 3: jerk) and
            control weight (default :func:`lfd.lqt.default_r` for the model's ``scale``).
        max_duration, final_segment : passed to :func:`lfd.viterbi.hsmm_viterbi`.

        Returns
        -------
        :class:`Reproduction` (states ``s*``, reference ``pos``/``vel``/``acc``, global GMM).
        """
        self._require_fitted()
        man = self.manifold
        if not (isinstance(man, Euclidean) or man == R3S3):
            raise ValueError(f"reproduce: the LQT needs R^n or R^3 x S^3, the model is on {man}")
        if man == R3S3 and self.scale != 1.0 and r is None:
            raise ValueError(
                "reproduce: give r for scale != 1 on R^3 x S^3 (the pose LQT has one control "
                "weight for lengths and radians)"
            )
        if isinstance(T, bool) or int(T) != T or T < 1:
            raise ValueError(f"reproduce: T must be a positive integer number of steps, got {T!r}")
        x0 = man.check(np.asarray(x0, dtype=float), "x0")
        if x0.shape != (man.dim,):
            raise ValueError(f"x0: expected one point of shape ({man.dim},), got {x0.shape}")
        means, covs = self.global_gmm(frames)
        log_obs = self.log_obs(x0[None], means, covs)  # step 1 observed
        log_final = None
        if final is not None:
            final = man.check(np.asarray(final, dtype=float), "final")
            if final.shape != (man.dim,):
                raise ValueError(
                    f"final: expected one point of shape ({man.dim},), got {final.shape}"
                )
            if T < 2:
                raise ValueError("reproduce: a final observation needs T >= 2 (step 1 is x0)")
            log_final = self.log_obs(final[None], means, covs)[0]
        s = hsmm_viterbi(self.log_pi, self.log_trans, self.dur_mean, self.dur_std, log_obs,
                         int(T), log_obs_final=log_final, max_duration=max_duration,
                         final_segment=final_segment)  # fmt: skip
        prec = np.linalg.inv(covs)
        if isinstance(man, Euclidean):
            ref = lqt(means[s], prec[s], dt, order=order, r=r, scale=self.scale, x0=x0)
            pos = ref.pos
        else:
            ref = lqt_pose(means[s], prec[s], dt, order=order, r=r, x0=x0)
            pos = ref.pose
        return Reproduction(states=s, pos=pos, vel=ref.vel, acc=ref.acc, means=means, covs=covs)

    # ----------------------------------------------------------------------------------------
    @classmethod
    def from_params(
        cls,
        priors: np.ndarray,
        means: np.ndarray,
        covs: np.ndarray,
        trans: np.ndarray,
        dur_mean: np.ndarray,
        dur_std: np.ndarray,
        manifold: Manifold = R3S3,
        *,
        initial: np.ndarray | None = None,
        **options: Any,
    ) -> TPHSMM:
        """A model from given parameters (eq. 1), e.g. from another library, ready for
        :meth:`global_gmm`, :meth:`log_obs`, :meth:`reproduce`, :meth:`save` and as ``init``
        of a fit.

        Parameters
        ----------
        priors : (K,) mixing weights ``pi_k`` (sum 1).
        means : (P, K, dim) local means ``mu_k^(p)`` on ``manifold``.
        covs : (P, K, d, d) local covariances ``Sigma_k^(p)`` (symmetric positive definite).
        trans : (K, K) transition probabilities ``a_hk`` (row h = from; the diagonal is
            ignored: staying is the durations' business; a zero is an impossible transition).
        dur_mean, dur_std : (K,) duration means and standard deviations in steps
            (``dur_std > 0``).
        manifold : the manifold of the points (default R^3 x S^3).
        initial : (K,) initial state distribution of eq. 2 (default: ``priors``).
        options : the constructor's other parameters (``reg``, ``scale``, ...; they matter for
            a later fit, not for the model given here).
        """
        K = int(np.shape(priors)[0]) if np.ndim(priors) == 1 else -1
        if K < 1:
            raise ValueError(f"priors: expected shape (K,) with K >= 1, got {np.shape(priors)}")
        model = cls(K, manifold, **options)
        man = model.manifold
        priors = _probabilities(priors, (K,), "priors", normalised=True)
        if np.ndim(means) != 3:
            raise ValueError(f"means: expected shape (P, {K}, {man.dim}), got {np.shape(means)}")
        P = int(np.shape(means)[0])
        means = man.check(_param_array(means, (P, K, man.dim), "means"), "means")
        covs = _param_array(covs, (P, K, man.tdim, man.tdim), "covs")
        for p in range(P):
            for k in range(K):
                c = covs[p, k]
                if np.abs(c - c.T).max() > 1e-9 * max(np.abs(c).max(), 1e-300):
                    raise ValueError(f"covs[{p}, {k}] is not symmetric")
                if np.linalg.eigvalsh(c).min() <= 0:
                    raise ValueError(f"covs[{p}, {k}] is not positive definite")
        trans = _probabilities(trans, (K, K), "trans", normalised=False)
        if initial is None:
            initial = priors
        initial = _probabilities(initial, (K,), "initial", normalised=True)
        dur_mean = _param_array(dur_mean, (K,), "dur_mean")
        dur_std = _param_array(dur_std, (K,), "dur_std")
        if (dur_std <= 0).any():
            k = int(np.argmax(dur_std <= 0))
            raise ValueError(f"dur_std: must be > 0 (steps), got {dur_std[k]!r} for component {k}")
        with np.errstate(divide="ignore"):
            log_trans = np.log(trans)
            log_pi = np.log(initial)
        np.fill_diagonal(log_trans, -np.inf)
        model.priors = priors
        model.local_means = means
        model.local_covs = covs
        model.log_pi = log_pi
        model.log_trans = log_trans
        model.dur_mean = dur_mean
        model.dur_std = dur_std
        model.visited = np.ones(K, dtype=bool)
        model.responsibilities = []
        model.log_likelihood_history = np.zeros(0)
        model.n_iter = 0
        model.converged = False
        model.stay = None
        model.warm_started = False
        model._fitted = True
        return model

    # ----------------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the fitted model as an ``lfd.tphsmm`` version 1 archive (see :mod:`lfd.io`)."""
        self._require_fitted()
        arrays = {
            "priors": self.priors,
            "local_means": self.local_means,
            "local_covs": self.local_covs,
            "log_pi": self.log_pi,
            "log_trans": self.log_trans,
            "dur_mean": self.dur_mean,
            "dur_std": self.dur_std,
            "reg": self.reg,
            "log_likelihood_history": self.log_likelihood_history,
            "responsibilities": np.concatenate(
                [np.zeros((0, self.n_components))] + list(self.responsibilities), axis=0
            ),
            "lengths": np.array([len(r) for r in self.responsibilities], dtype=np.int64),
            "visited": self.visited,
        }
        if getattr(self, "stay", None) is not None:
            arrays["stay"] = self.stay  # optional (older files lack it): warm starts use it
        meta = {
            "manifold": self.manifold.name,
            "n_components": self.n_components,
            "max_iter": self.max_iter,
            "tol": self.tol,
            "min_duration_std": self.min_duration_std,
            "trans_prior": self.trans_prior,
            "karcher_iter": self.karcher_iter,
            "topology": self.topology,
            "min_stay": self.min_stay,
            "n_iter": self.n_iter,
            "converged": self.converged,
            "warm_started": bool(getattr(self, "warm_started", False)),
        }
        if self.scale != 1.0:  # only then: files of models in metres stay as they were
            meta["scale"] = self.scale
        save_archive(path, TPHSMM_KIND, TPHSMM_VERSION, arrays, meta)

    @classmethod
    def load(cls, path: str | os.PathLike) -> TPHSMM:
        """Read a model written by :meth:`save`; refuses other kinds and versions."""
        arrays, meta = load_archive(path, TPHSMM_KIND, (TPHSMM_VERSION,))
        try:
            manifold = _manifold_from_name(meta["manifold"])
            model = cls(
                meta["n_components"],
                manifold,
                reg=arrays["reg"],
                max_iter=meta["max_iter"],
                tol=meta["tol"],
                min_duration_std=meta["min_duration_std"],
                trans_prior=meta["trans_prior"],
                karcher_iter=meta["karcher_iter"],
                topology=meta["topology"],
                min_stay=meta["min_stay"],
            )
            K, d, t = model.n_components, manifold.dim, manifold.tdim
            P = arrays["local_means"].shape[0]
            expected = {
                "priors": (K,),
                "local_means": (P, K, d),
                "local_covs": (P, K, t, t),
                "log_pi": (K,),
                "log_trans": (K, K),
                "dur_mean": (K,),
                "dur_std": (K,),
                "visited": (K,),
            }
            for name, shape in expected.items():
                if arrays[name].shape != shape:
                    raise FormatError(
                        f"array {name!r} has shape {arrays[name].shape}, expected {shape}"
                    )
            lengths = arrays["lengths"]
            resp = arrays["responsibilities"]
            if resp.shape != (int(lengths.sum()), K):
                raise FormatError(f"responsibilities of shape {resp.shape} do not match lengths")
        except (KeyError, ValueError) as e:
            raise FormatError(f"{path}: inconsistent TP-HSMM archive: {e}") from None
        for name in expected:
            setattr(model, name, arrays[name])
        model.reg = arrays["reg"]
        model.log_likelihood_history = arrays["log_likelihood_history"]
        model.responsibilities = (
            list(np.split(resp, np.cumsum(lengths)[:-1], axis=0)) if len(lengths) else []
        )
        model.scale = _check_scale(meta.get("scale", 1.0))  # `reg` is stored in data units
        model.n_iter = int(meta["n_iter"])
        model.converged = bool(meta["converged"])
        model.warm_started = bool(meta.get("warm_started", False))
        stay = arrays.get("stay")
        if stay is not None and stay.shape != (model.n_components,):
            raise FormatError(f"{path}: array 'stay' has shape {stay.shape}, expected ({K},)")
        model.stay = stay
        model._fitted = True
        return model
