"""Parity plots (the paper's Fig. 9 and Fig. 10) and force-slice views of recorded runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tendon_grasp_ros.analysis.paper import PAPER
from tendon_grasp_ros.analysis.run_analysis import RunAnalysis, zero_intercept_fit
from tendon_grasp_ros.analysis.slices import force_slice


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def parity_plot(runs: list[RunAnalysis], path: Path, volume: bool = False) -> Path | None:
    """Measured vs predicted quality (or volume^(1/d)) of runs with the zero-intercept fit."""
    rows = [r.as_dict() for r in runs if r.valid]  # an invalid run is no point of the fit
    return parity_rows_plot(rows, path, volume)


def parity_rows_plot(rows: list[dict], path: Path, volume: bool = False) -> Path | None:
    """The parity plot of analysis rows (``RunAnalysis.as_dict()``; those that say
    ``valid: true`` and hold finite numbers are drawn):
    measured on predicted quality (Fig. 9) or volume^(1/d) (Fig. 10), the zero-intercept
    fit and the paper's slope as a reference line. None when fewer than 2 runs are valid."""
    if volume:
        keys = ("predicted_volume_root", "measured_volume_root")
        label, paper = "volume$^{1/d}$ of the grasp wrench set (N)", PAPER["volume_slope"]
    else:
        keys = ("predicted_quality", "measured_quality")
        label, paper = "grasp quality (N)", PAPER["quality_slope"]
    ok = [r for r in rows if r.get("valid") is True and all(_finite(r.get(k)) for k in keys)]
    return parity_points_plot(
        [r[keys[0]] for r in ok],
        [r[keys[1]] for r in ok],
        [str(r.get("grasp")) for r in ok],
        path,
        label,
        paper,
    )


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)


def parity_points_plot(
    x, y, groups: list[str], path: Path, label: str, paper_slope: float | None = None,
    predicted: str = "predicted",
) -> Path | None:  # fmt: skip
    """Points ``y`` on ``x`` by group, the parity line, the zero-intercept fit and (given)
    the paper's slope; None when fewer than 2 points."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) < 2 or not np.any(x):
        return None
    slope, r2 = zero_intercept_fit(x, y)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.2))
    for g, marker in zip(sorted(set(groups)), "osD^v"):
        sel = [i for i, k in enumerate(groups) if k == g]
        ax.scatter(x[sel], y[sel], marker=marker, label=g)
    top = 1.1 * max(x.max(), y.max())
    ax.plot([0, top], [0, top], "k--", lw=1, label="parity")
    ax.plot([0, top], [0, slope * top], "r-", lw=1.2, label=f"fit: slope {slope:.2f}, R² {r2:.2f}")
    if paper_slope is not None:
        ax.plot(
            [0, top], [0, paper_slope * top], ":", color="0.35", lw=1.2,
            label=f"paper: slope {paper_slope:.2f}",
        )  # fmt: skip
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.set_xlabel(f"{predicted} {label}")
    ax.set_ylabel(f"measured {label}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)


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
