"""Parity plots (the paper's Fig. 9 and Fig. 10) and force-slice views of recorded runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tendon_grasp_ros.analysis.run_analysis import RunAnalysis, zero_intercept_fit
from tendon_grasp_ros.analysis.slices import force_slice


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def parity_plot(runs: list[RunAnalysis], path: Path, volume: bool = False) -> Path | None:
    """Measured vs predicted quality (or volume^(1/d)) with the zero-intercept fit."""
    ok = [r for r in runs if r.valid]  # an invalid run is no point of the regression
    if len(ok) < 2:
        return None
    if volume:
        x = np.array([r.volume_root(False) for r in ok])
        y = np.array([r.volume_root(True) for r in ok])
        label = "volume$^{1/d}$ of the grasp wrench set (N)"
    else:
        x = np.array([r.reference_quality for r in ok])
        y = np.array([r.measured_quality for r in ok])
        label = "grasp quality (N)"
    slope, r2 = zero_intercept_fit(x, y)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.2))
    grasps = sorted({r.prediction.grasp for r in ok})
    for g, marker in zip(grasps, "osD^v"):
        sel = [i for i, r in enumerate(ok) if r.prediction.grasp == g]
        ax.scatter(x[sel], y[sel], marker=marker, label=g)
    top = 1.1 * max(x.max(), y.max())
    ax.plot([0, top], [0, top], "k--", lw=1, label="parity")
    ax.plot([0, top], [0, slope * top], "r-", lw=1.2, label=f"fit: slope {slope:.2f}, R² {r2:.2f}")
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.set_xlabel(f"predicted {label}")
    ax.set_ylabel(f"measured {label}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def force_slice_plot(run: RunAnalysis, path: Path) -> Path | None:
    """Predicted and measured 3-D force portions (torque zero) side by side."""
    if not run.ok:
        return None
    p = run.prediction
    pred = force_slice(p.vertices, p.basis, p.torque_scale_m, scaled=True)
    meas = force_slice(run.holds.mean, p.basis, p.torque_scale_m)
    if pred is None:
        return None
    plt = _pyplot()
    from scipy.spatial import ConvexHull

    fig = plt.figure(figsize=(10, 4.8))
    lim = float(np.max(np.abs(pred))) * 1.1
    for k, (pts, title) in enumerate(((pred, "predicted"), (meas, "measured"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        if pts is not None and len(pts) >= 4:
            hull = ConvexHull(pts)
            ax.plot_trisurf(
                pts[:, 0],
                pts[:, 1],
                pts[:, 2],
                triangles=hull.simplices,
                alpha=0.35,
                color="tab:blue" if k == 0 else "tab:orange",
                edgecolor="k",
                linewidth=0.2,
            )
        else:
            ax.text2D(0.3, 0.5, "origin not inside:\nno force portion", transform=ax.transAxes)
        for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
            setter(-lim, lim)
        ax.set_xlabel("fx (N)")
        ax.set_ylabel("fy (N)")
        ax.set_zlabel("fz (N)")
        ax.set_title(f"{title} ({p.grasp}, {p.design})")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
