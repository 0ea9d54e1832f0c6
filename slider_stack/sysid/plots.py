"""Plots of a fit (matplotlib, Agg): measured vs initial vs fitted joint trajectories (the report's Figure 8) and
the cost over rollouts."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from slider_stack.sysid.recording import Recording


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trajectories(rec: Recording, q_initial: np.ndarray, q_fitted: np.ndarray, path: str | Path,
                      joints: Sequence[str] | None = None) -> Path:
    """Figure 8: one panel per joint (default: the driven ones), measured, initial-model and fitted-model q."""
    plt = _plt()
    names = list(joints or rec.driven or rec.joints)
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.6 * len(names)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        c = rec.column(name)
        ax.plot(rec.t, rec.q[:, c], color="0.3", lw=1.0, label="measured")
        ax.plot(rec.t, q_initial[:, c], "--", color="tab:red", lw=1.0, label="initial model")
        ax.plot(rec.t, q_fitted[:, c], color="tab:blue", lw=1.0, label="fitted model")
        ax.plot(rec.t, rec.cmd_q[:, c], ":", color="0.6", lw=0.8, label="command")
        ax.set_ylabel(f"{name}\n(m)" if "slide" in name else f"{name}\n(rad)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", ncol=4, fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle("measured vs initial vs fitted trajectories")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_cost(traces: Mapping[str, Sequence[tuple[int, float, np.ndarray]]], path: str | Path) -> Path:
    """Best cost (trajectory MSE) over rollouts, one line per estimator."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, trace in traces.items():
        if trace:
            r, c = zip(*[(t[0], t[1]) for t in trace])
            ax.step(r, c, where="post", label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("rollouts")
    ax.set_ylabel("best cost (normalised position MSE)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
