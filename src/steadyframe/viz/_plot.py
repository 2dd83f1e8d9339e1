"""Trajectory plot: raw versus smoothed camera path."""

from __future__ import annotations

import os

import numpy as np

__all__ = ["plot_trajectory"]


def plot_trajectory(trajectory: np.ndarray, smoothed: np.ndarray, size: tuple[int, int],
                    path: str | os.PathLike, *, fps: float | None = None, title: str = "") -> str:
    """Draw x, y and angle of the raw and smoothed camera path to a PNG at ``path``.

    ``trajectory`` and ``smoothed`` are (N, 3, 3) matrices mapping frame 0 to
    frame i (see :mod:`steadyframe.trajectory`).  Returns the path written.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from ..trajectory import to_params

    raw = to_params(trajectory, size)
    smo = to_params(smoothed, size)
    n = len(raw)
    t = np.arange(n) / fps if fps else np.arange(n)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    rows = [(0, "x (px)", 1.0), (1, "y (px)", 1.0), (2, "angle (deg)", 180.0 / np.pi)]
    for ax, (col, label, k) in zip(axes, rows):
        ax.plot(t, raw[:, col] * k, lw=0.9, color="tab:red", label="raw")
        ax.plot(t, smo[:, col] * k, lw=1.6, color="tab:blue", label="smoothed")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("time (s)" if fps else "frame")
    fig.suptitle(title or "camera trajectory: raw vs smoothed")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)
