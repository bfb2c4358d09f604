"""Plotting helpers shared by the book's pages (matplotlib only; no algorithms here)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import FancyBboxPatch

__all__ = ["method_diagram", "covariance_ellipse", "plot_gaussians_2d"]


def _box(ax, xy, w, h, text, color, fontsize=9):
    x, y = xy
    patch = FancyBboxPatch(
        (x, y), w, h, boxstyle="round,pad=0.02,rounding_size=0.04", linewidth=1.2,
        edgecolor="0.25", facecolor=color,
    )  # fmt: skip
    ax.add_patch(patch)
    ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=fontsize, wrap=True)
    return (x, y, w, h)


def _arrow(ax, a, b, text=None, rad=0.0):
    ax.annotate(
        "", xy=b, xytext=a,
        arrowprops=dict(arrowstyle="-|>", lw=1.3, color="0.2", connectionstyle=f"arc3,rad={rad}"),
    )  # fmt: skip
    if text:
        ax.text((a[0] + b[0]) / 2, (a[1] + b[1]) / 2 + 0.03, text, ha="center", va="bottom",
                fontsize=8, color="0.15")  # fmt: skip


def method_diagram(ax=None):
    """Fig. 2 of the paper: offline learning (left) and online execution (right).

    Each box names the ``lfd`` function that implements it, so the figure doubles as a map of the
    library.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(11, 4.6))
    ax.set_xlim(0, 11)
    ax.set_ylim(0, 4.6)
    ax.axis("off")
    off, on, ctl = "#dbe9f6", "#e3f1dc", "#f8e3cf"
    ax.text(2.6, 4.4, "Offline learning (Sec. V-A)", ha="center", fontsize=11, weight="bold")
    ax.text(8.0, 4.4, "Online execution (Sec. V-B, Alg. 1)", ha="center", fontsize=11,
            weight="bold")  # fmt: skip
    ax.plot([5.35, 5.35], [0.1, 4.3], ls="--", color="0.6", lw=1)

    _box(ax, (0.1, 3.2), 2.1, 0.8, "demonstrations $D_m$\n$(x, \\dot x, \\ddot x, f, p)$\n"
         "lfd.Demo", "white")  # fmt: skip
    _box(ax, (2.8, 3.2), 2.3, 0.8, "attractor demos $\\Psi_m$\neq. 5: lfd.attractor", off)
    _box(ax, (2.8, 1.9), 2.3, 0.9, "attractor model $\\Theta_y$\nTP-HSMM, EM (eq. 1)\n"
         "lfd.tphsmm", off)  # fmt: skip
    _box(ax, (0.1, 1.9), 2.1, 0.9, "stiffness model\n$\\{K_k^{\\rho,\\star}\\}$, SDP (eqs. 6-7)\n"
         "lfd.stiffness", off)  # fmt: skip
    _arrow(ax, (2.2, 3.6), (2.8, 3.6))
    _arrow(ax, (3.95, 3.2), (3.95, 2.8))
    _arrow(ax, (2.8, 2.35), (2.2, 2.35), "$p_{t,k}$, $\\mu_k$")
    _arrow(ax, (1.15, 3.2), (1.15, 2.8), "$x, \\dot x, \\ddot x, f$")

    _box(ax, (5.7, 3.2), 2.2, 0.8, "new scene: frames\n$(b^{(p)}, A^{(p)})$ -> global GMM\n"
         "lfd.frames", on)  # fmt: skip
    _box(ax, (8.4, 3.2), 2.4, 0.8, "modified Viterbi (eq. 2)\n$s^\\star$, virtual attractors\n"
         "lfd.viterbi", on)  # fmt: skip
    _box(ax, (8.4, 1.9), 2.4, 0.9, "transition $k_y$ (eq. 9)\n+ LQT: $Y^\\star, \\dot Y^\\star, "
         "\\ddot Y^\\star$\nlfd.lqt", on)  # fmt: skip
    _box(ax, (5.6, 1.9), 2.0, 0.9, "impedance control (eq. 8)\n$F = K_{s^\\star}(y^\\star - x)"
         " + \\dots$\nlfd.sim.impedance", ctl, fontsize=8)  # fmt: skip
    _box(ax, (5.7, 0.35), 5.1, 0.9, "robot + scene (MuJoCo): measured $x_t, \\dot x_t, f_t$, "
         "part poses $p_t$\nlfd.sim", "white")  # fmt: skip
    _arrow(ax, (7.9, 3.6), (8.4, 3.6))
    _arrow(ax, (9.6, 3.2), (9.6, 2.8))
    _arrow(ax, (8.4, 2.35), (7.6, 2.35))
    ax.text(8.0, 2.25, "$y^\\star_t$, $K_{s^\\star_t}$", ha="center", va="top", fontsize=8)
    _arrow(ax, (6.6, 1.9), (6.6, 1.25))
    ax.text(6.7, 1.55, "torques $\\tau$", fontsize=8, va="center")
    _arrow(ax, (9.6, 1.25), (9.6, 1.9), "observations", rad=0.0)
    _arrow(ax, (5.1, 2.35), (5.7, 3.45), "$\\Theta_y$", rad=-0.2)
    _arrow(ax, (1.15, 1.9), (6.2, 1.9), rad=0.25)
    ax.text(3.6, 1.2, "$\\{K_k^{\\rho,\\star}\\}$", ha="center", fontsize=9)
    return ax


def covariance_ellipse(mean, cov, nstd: float = 2.0, n: int = 64) -> np.ndarray:
    """Points (n, 2) of the ``nstd``-sigma ellipse of a 2-D Gaussian."""
    mean = np.asarray(mean, dtype=float)
    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float))
    a = np.linspace(0, 2 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1)
    return mean + nstd * (circle * np.sqrt(np.maximum(vals, 0))) @ vecs.T


def plot_gaussians_2d(ax, means, covs, color="C0", nstd=2.0, alpha=0.25, label=None, dims=(0, 1)):
    """Filled covariance ellipses of Gaussians projected on ``dims``."""
    i, j = dims
    for k, (m, c) in enumerate(zip(means, covs)):
        sub = np.asarray(c)[np.ix_([i, j], [i, j])]
        e = covariance_ellipse(np.asarray(m)[[i, j]], sub, nstd)
        ax.fill(e[:, 0], e[:, 1], color=color, alpha=alpha, lw=0,
                label=label if k == 0 else None)  # fmt: skip
        ax.plot(e[:, 0], e[:, 1], color=color, lw=0.8)
    return ax
