"""Figures of the design optimization (:mod:`.optimization`), as the seed paper's Fig. 7 and 8."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

FAMILY_STYLE = {"N+1": ("o", "tab:blue"), "N+2": ("s", "tab:orange"), "2N": ("^", "tab:green")}
PATH_COLORS = ["black", "tab:red", "tab:purple", "tab:brown", "tab:pink"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_fitness_map(data: dict[str, Any], path: Path) -> None:
    """Fig. 7: quality in grasp 1 vs grasp 2 of every routing, with optimization paths.

    Dashed lines are iso-fitness lines (fitness = sum of the two qualities).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    grasps = None
    top = 0.0
    for family, fam in data["routings"].items():
        q = [list(v["qualities"].values()) for v in fam.values()]
        grasps = grasps or list(next(iter(fam.values()))["qualities"])
        q = np.array(q)
        marker, color = FAMILY_STYLE.get(family, ("x", "gray"))
        ax.scatter(
            q[:, 0],
            q[:, 1],
            s=14,
            marker=marker,
            color=color,
            alpha=0.55,
            label=f"{family} routings ({len(q)}), large pulleys, even tensions",
        )
        top = max(top, float(q.max()))
    for (name, e), color in zip(data["designs"].items(), PATH_COLORS):
        if "mcmc" not in e:
            continue
        pts = [list(e["initial"]["qualities"].values()), list(e["pulley"]["qualities"].values())]
        pts += [list(q.values()) for q in e["mcmc"]["chain_qualities"]]
        pts = np.array(pts)
        ax.plot(pts[:, 0], pts[:, 1], "-", color=color, lw=1.2)
        ax.plot(*pts[0], "o", color=color, mfc="white", ms=7)
        ax.plot(*pts[1], "D", color=color, ms=5)
        ax.plot(
            *pts[-1],
            "*",
            color=color,
            ms=13,
            label=f"{name}: {e['initial']['fitness']:.3f} -> {e['mcmc']['fitness']:.3f} N",
        )
        top = max(top, float(pts.max()))
    lim = 1.08 * top
    for c in np.linspace(0, 2 * lim, 9)[1:]:
        ax.plot([0, c], [c, 0], "--", color="0.8", lw=0.8, zorder=0)
    ax.set_xlim(0, lim)
    ax.set_ylim(0, lim)
    names = grasps or ["grasp 1", "grasp 2"]
    ax.set_xlabel(f"grasp quality, {names[0]} (N)")
    ax.set_ylabel(f"grasp quality, {names[1] if len(names) > 1 else ''} (N)")
    ax.set_title(
        "Grasp quality of all routings and optimization paths\n"
        "(open circle: unoptimized, diamond: pulley sizes, star: tensions)"
    )
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_design_change(entry: dict[str, Any], name: str, path: Path) -> None:
    """Fig. 8: a design before and after optimization (moment arms and max tensions)."""
    plt = _pyplot()
    S = np.array(entry["routing"])
    before_r = np.where(S != 0, 8.0, 0.0) * S
    after_r = np.array(entry["pulley"]["radii_m"]) * 1e3 * S
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), gridspec_kw={"width_ratios": [1, 1, 1.2]})
    for ax, R, title in (
        (axes[0], before_r, "moment arms before (mm)"),
        (axes[1], after_r, "moment arms after (mm)"),
    ):
        ax.imshow(R, cmap="coolwarm", vmin=-8, vmax=8)
        for (i, j), v in np.ndenumerate(R):
            ax.text(j, i, f"{v:+.1f}" if v else "0", ha="center", va="center", fontsize=9)
        ax.set_xticks(range(S.shape[1]), [f"t{j + 1}" for j in range(S.shape[1])])
        ax.set_yticks(range(S.shape[0]), ["joint 1", "joint 2", "joint 3"][: S.shape[0]])
        ax.set_title(title)
    F0 = np.array(entry["initial"]["max_tensions_n"])
    F1 = np.array(entry["mcmc"]["max_tensions_n"])
    x = np.arange(len(F0))
    axes[2].bar(x - 0.2, F0, 0.4, label="before")
    axes[2].bar(x + 0.2, F1, 0.4, label="after")
    axes[2].set_xticks(x, [f"t{j + 1}" for j in x])
    axes[2].set_ylabel("maximal tension (N)")
    axes[2].legend()
    axes[2].set_title("maximal tendon tensions (sum fixed)")
    f0, f1 = entry["initial"]["fitness"], entry["mcmc"]["fitness"]
    fig.suptitle(
        f"{name}: fitness {f0:.3f} N -> {entry['pulley']['fitness']:.3f} N (pulleys)"
        f" -> {f1:.3f} N (tensions), {100 * (f1 - f0) / f0:+.0f} %"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def write_figures(results_path: Path, out_dir: Path, naive_name: str) -> list[Path]:
    data = json.loads(Path(results_path).read_text())
    paths = [out_dir / "fig7_routings_fitness.png"]
    plot_fitness_map(data, paths[0])
    if "mcmc" in data["designs"].get(naive_name, {}):
        paths.append(out_dir / "fig8_naive_2n.png")
        plot_design_change(data["designs"][naive_name], naive_name, paths[1])
    return paths
