"""The seed paper's experimental figures, and a campaign's figures beside them.

From Sec. 3.2 and 4 of the paper: measured on predicted grasp quality, a zero-intercept
regression of slope 0.70 (Fig. 9); measured on predicted volume^(1/5), slope 0.91 (Fig. 10);
and, in Grasp 1, the optimized best 2N design's measured quality 223 % above that of the
unoptimized naive 2N design. The paper's text gives no R² for either regression.
"""

from __future__ import annotations

#: The paper's figures; a ratio is measured quality of the first design over the second's.
PAPER = {
    "quality_slope": 0.70,
    "volume_slope": 0.91,
    "quality_r2": None,
    "volume_r2": None,
    "best_2n_optimized_vs_naive_2n_grasp_1": 3.23,
}
#: The two tests of the paper's quality comparison: (design, grasp) over (design, grasp).
QUALITY_COMPARISON = (("best_2n_optimized", "grasp_1"), ("naive_2n", "grasp_1"))

LABELS = {
    "quality_slope": "quality slope (Fig. 9)",
    "quality_r2": "quality R²",
    "volume_slope": "volume^(1/d) slope (Fig. 10)",
    "volume_r2": "volume^(1/d) R²",
    "best_2n_optimized_vs_naive_2n_grasp_1": "best 2N optimized vs naive 2N, grasp 1",
}


def quality_comparison(rows: list[dict]) -> float | None:
    """Measured quality of the best 2N optimized design over the naive 2N's in grasp 1
    (valid runs only: a row that does not say ``valid: true`` is not one; None when either
    is missing)."""
    (d1, g1), (d2, g2) = QUALITY_COMPARISON

    def measured(design: str, grasp: str) -> float | None:
        for r in rows:
            if r.get("design") == design and r.get("grasp") == grasp and r.get("valid") is True:
                return r.get("measured_quality")
        return None

    a, b = measured(d1, g1), measured(d2, g2)
    if a is None or not b:
        return None
    return a / b


def comparison_table(summary: dict) -> list[str]:
    """Lines of a table: each paper figure beside the campaign's."""

    def show(key: str, value) -> str:
        if value is None:
            return "not stated" if key.endswith("r2") else "-"
        if key.startswith("best_"):
            return f"{value - 1:+.0%}"
        return f"{value:.3f}"

    lines = [f"{'figure':<40} {'paper':>10} {'simulated':>10}"]
    for key, label in LABELS.items():
        lines.append(f"{label:<40} {show(key, PAPER[key]):>10} {show(key, summary.get(key)):>10}")
    return lines
