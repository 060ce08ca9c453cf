"""The one-page HTML report of a trial (``report.html`` beside its bag) and of a set of runs.

A trial's page shows, in this order: the verdict (valid, or INVALID with every reason, as
``result.json`` says; a bag without one is judged here, and the page says so), predicted
against measured quality and volume, the predicted and measured 3-D force portions, one row
per vertex pair (set-point tensions, predicted and measured wrench, the error, whether its
hold was accepted and why not), the tension tracking of each tendon, the rig's diagnostics
during the trial, and the calibration where the run directory holds one. A set of runs gets
a page with the Fig. 9 / Fig. 10 parity plots, the paper's figures beside the set's, and a
row per run.

Everything is inline (figures as PNG data URIs, no script, no external link), so the file
opens anywhere, alone. Writing a report never changes a result: a part that cannot be drawn
says why in its place.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

REPORT_NAME = "report.html"
CALIBRATION_NAMES = ("calibration.json", "losses.yaml", "losses.json")

_STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.6em; }
.verdict { padding: 0.8em 1em; border-radius: 6px; font-size: 1.2em; }
.valid { background: #d9f2d9; border: 2px solid #2e7d32; }
.invalid { background: #fbdada; border: 2px solid #c62828; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 2px 6px; text-align: right; }
th { background: #eee; } td.l, th.l { text-align: left; }
tr.rejected td { background: #fff0e0; } tr.missing td { color: #888; }
img { max-width: 100%; } .note { color: #555; font-size: 0.9em; }
"""


def _e(value: Any) -> str:
    return html.escape(str(value))


def _num(value: Any, digits: int = 4) -> str:
    if isinstance(value, bool) or value is None:
        return "-" if value is None else str(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return _e(value)
    return f"{v:.{digits}g}" if math.isfinite(v) else str(v)


def _figure(fig) -> str:
    """A matplotlib figure as an inline ``<img>`` (PNG data URI); the figure is closed."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    return f'<img class="figure" alt="figure" src="data:image/png;base64,{data}">'


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _page(title: str, body: list[str]) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{_e(title)}</title><style>{_STYLE}</style></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )


def _verdict(result: dict, judged_here: bool) -> list[str]:
    valid = result.get("valid") is True
    out = [
        f'<div class="verdict {"valid" if valid else "invalid"}" id="verdict">'
        f"<b>{'VALID' if valid else 'INVALID'}</b>"
    ]
    reasons = result.get("reasons") or []
    if not valid and not reasons:
        reasons = ["the result says invalid without a reason"]
    if reasons:
        out.append("<ul>" + "".join(f"<li>{_e(r)}</li>" for r in reasons) + "</ul>")
    out.append("</div>")
    if judged_here:
        out.append(
            '<p class="note">No result.json beside the bag: judged from the bag alone, as '
            "<code>tendon-grasp analyze</code> does.</p>"
        )
    return out


def _quality_table(result: dict) -> list[str]:
    rows = [
        (
            "grasp quality (N)",
            "predicted_quality",
            "measured_quality",
            result.get("quality_ratio"),
        ),
        ("volume<sup>1/d</sup> (N)", "predicted_volume_root", "measured_volume_root", None),
        ("volume", "predicted_volume", "measured_volume", None),
    ]
    out = [
        "<h2>Predicted and measured</h2>",
        '<table id="quality"><tr><th class="l"></th><th>predicted</th><th>measured</th>'
        "<th>measured / predicted</th></tr>",
    ]
    for label, pk, mk, ratio in rows:
        p, m = result.get(pk), result.get(mk)
        if ratio is None and isinstance(p, (int, float)) and isinstance(m, (int, float)) and p:
            ratio = m / p
        out.append(
            f'<tr><td class="l">{label}</td><td>{_num(p)}</td><td>{_num(m)}</td>'
            f"<td>{_num(ratio)}</td></tr>"
        )
    out.append("</table>")
    steps = result.get("planned_steps") or result.get("steps_planned")
    full = result.get("predicted_quality_full_set")
    out.append(
        f'<p class="note">grasp {_e(result.get("grasp"))}, design {_e(result.get("design"))}, '
        f"dimension {_e(result.get('dimension'))}; {_e(result.get('holds_used'))} holds used"
        f" of {_e(steps)} steps; prediction of the full set {_num(full)} N.</p>"
    )
    return out


def force_portions(run) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The predicted and the measured 3-D force portions (torque zero; vertices k x 3, N)
    of an analysed run (None where a set does not hold the origin)."""
    from tendon_grasp_ros.analysis.slices import force_slice

    p = run.prediction
    if p is None:
        return None, None
    pred = force_slice(p.vertices, p.basis, p.torque_scale_m, scaled=True)
    meas = None
    if run.holds is not None and len(run.holds.mean) >= 4:
        meas = force_slice(run.holds.mean, p.basis, p.torque_scale_m)
    return pred, meas


def _force_figure(run) -> list[str]:
    out = ["<h2>Force portions (torque zero)</h2>"]
    pred, meas = force_portions(run)
    if pred is None:
        out.append('<p class="note" id="no-force-figure">No force portion: the predicted set '
                   "does not hold the origin, or the bag holds no prediction.</p>")  # fmt: skip
        return out
    plt = _pyplot()
    from scipy.spatial import ConvexHull, QhullError

    fig = plt.figure(figsize=(6.5, 5.2))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    for pts, colour, label in ((pred, "tab:blue", "predicted"), (meas, "tab:orange", "measured")):
        if pts is None or len(pts) < 4:
            continue
        try:
            hull = ConvexHull(pts)
        except QhullError:
            continue
        ax.plot_trisurf(pts[:, 0], pts[:, 1], pts[:, 2], triangles=hull.simplices, alpha=0.3,
                        color=colour, edgecolor="k", linewidth=0.15, label=label)  # fmt: skip
    lim = float(np.max(np.abs(pred))) * 1.1
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-lim, lim)
    ax.set_xlabel("fx (N)")
    ax.set_ylabel("fy (N)")
    ax.set_zlabel("fz (N)")
    ax.set_title("predicted (blue) and measured (orange), jr3_sensor frame")
    out.append(_figure(fig))
    if meas is None:
        out.append('<p class="note">The measured set does not hold the origin: no measured '
                   "force portion.</p>")  # fmt: skip
    return out


def _vertex_rows(bag, run, result: dict) -> list[str]:
    from tendon_grasp_ros.analysis.records import read_plan

    out = ["<h2>Vertex pairs</h2>"]
    try:
        plan = read_plan(bag)
    except ValueError as err:
        out.append(f'<p class="note">No plan to list: {_e(err)}</p>')
        return out
    measured: dict[int, np.ndarray] = {}
    if run.holds is not None:
        for w, mean in zip(run.holds.windows, run.holds.mean, strict=True):
            measured[w.step] = mean
    rejected: dict[int, list[str]] = {}
    for r in list(result.get("rejected_holds") or []) + list(
        result.get("online_rejected_holds") or []
    ):
        if isinstance(r, dict) and isinstance(r.get("step"), int):
            why = r.get("reasons") or r.get("reason") or r.get("why") or "rejected"
            rejected.setdefault(r["step"], []).append(
                "; ".join(map(str, why)) if isinstance(why, list) else str(why)
            )
    excluded = set(result.get("excluded_steps") or [])
    out.append(
        '<table id="vertices"><tr><th>step</th><th>pair</th>'
        f'<th class="l">set-point tensions (N), {_e(", ".join(plan.tendon_names))}</th>'
        '<th class="l">predicted wrench (N, N·m)</th><th class="l">measured wrench</th>'
        '<th>|force error| (N)</th><th>|torque error| (N·m)</th><th class="l">hold</th></tr>'
    )
    for k, step in enumerate(plan.steps):
        pred = np.asarray(step.predicted_wrench, dtype=float).copy()
        if pred.shape == (6,):  # the plan keeps torques divided by the torque scale
            pred[3:] *= plan.torque_scale_m
        mean = measured.get(k)
        if mean is not None and k not in excluded:
            status, cls = "accepted", ""
            err = mean - pred if pred.shape == (6,) else None
        else:
            why = rejected.get(k) or (["excluded from the analysis"] if k in excluded else [])
            status = "rejected: " + "; ".join(why) if why else "not measured"
            cls = "rejected" if why else "missing"
            err = None
        ferr = "-" if err is None else _num(np.linalg.norm(err[:3]), 3)
        terr = "-" if err is None else _num(np.linalg.norm(err[3:]), 3)
        out.append(
            f'<tr class="{cls}"><td>{k}</td><td>{_e(tuple(step.pair))}</td>'
            f'<td class="l">{" ".join(_num(t, 3) for t in step.tensions_n)}</td>'
            f'<td class="l">{_vector(pred)}</td>'
            f'<td class="l">{"-" if mean is None else _vector(mean)}</td>'
            f'<td>{ferr}</td><td>{terr}</td><td class="l">{_e(status)}</td></tr>'
        )
    out.append("</table>")
    return out


def _vector(values) -> str:
    """A wrench as fixed-point numbers (3 decimals: mN and mN·m)."""
    return " ".join(f"{float(v):+.3f}" for v in values)


def _tracking_figure(bag) -> list[str]:
    from tendon_grasp_ros.analysis.run_analysis import tension_samples
    from tendon_grasp_ros.bag.cdr import joint_state_values

    out = ["<h2>Tension tracking</h2>"]
    sp_msgs = bag.messages.get("/tendons/setpoint", [])
    names: tuple[str, ...] = ()
    sp_t, sp_v = [], []
    for _, data in sp_msgs:
        try:
            stamp, msg_names, effort = joint_state_values(data)
        except Exception:  # a set-point that does not decode is not drawn
            continue
        if not names:
            names = msg_names
        if msg_names == names and len(effort) == len(names):
            sp_t.append(stamp)
            sp_v.append(effort)
    if not names:
        out.append('<p class="note">No set-points recorded: nothing to track.</p>')
        return out
    tension = tension_samples(bag, list(names))
    if tension is None:
        out.append('<p class="note">No tensions recorded for the set-points\' tendons.</p>')
        return out
    t, T = tension
    t0 = min(t[0], sp_t[0]) if sp_t else t[0]
    sp_t_a, sp_v_a = np.asarray(sp_t) - t0, np.asarray(sp_v, dtype=float)
    plt = _pyplot()
    n = len(names)
    cols = 4 if n > 4 else n
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.7 * cols, 1.9 * rows), sharex=True,
                             squeeze=False)  # fmt: skip
    stride = max(1, len(t) // 1500)  # a drawn line of at most 1,500 points per tendon
    for k, name in enumerate(names):
        ax = axes[k // cols][k % cols]
        ax.plot(t[::stride] - t0, T[::stride, k], lw=0.6, color="tab:blue", label="tension")
        if len(sp_t_a):
            ax.step(sp_t_a, sp_v_a[:, k], where="post", lw=0.6, color="tab:red",
                    label="set-point")  # fmt: skip
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=6)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis("off")
    axes[0][0].legend(fontsize=6)
    fig.supxlabel("time (s)", fontsize=8)
    fig.supylabel("tension (N)", fontsize=8)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.1, top=0.93, wspace=0.25, hspace=0.45)
    out.append(_figure(fig))
    if len(sp_t_a):
        idx = np.clip(np.searchsorted(sp_t_a, t - t0, side="right") - 1, 0, len(sp_t_a) - 1)
        err = T - sp_v_a[idx]
        out.append(
            '<table id="tracking"><tr><th class="l">tendon</th><th>rms error (N)</th>'
            "<th>max |error| (N)</th><th>peak tension (N)</th></tr>"
            + "".join(
                f'<tr><td class="l">{_e(name)}</td><td>{_num(np.sqrt(np.mean(err[:, k] ** 2)), 3)}'
                f"</td><td>{_num(np.max(np.abs(err[:, k])), 3)}</td>"
                f"<td>{_num(np.max(T[:, k]), 4)}</td></tr>"
                for k, name in enumerate(names)
            )
            + "</table>"
        )
    return out


_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def _diagnostics(bag) -> list[str]:
    out = ["<h2>Diagnostics during the trial</h2>"]
    if "/diagnostics" not in bag.topics or not bag.messages.get("/diagnostics"):
        out.append('<p class="note">No /diagnostics recorded.</p>')
        return out
    try:
        msgs = bag.decode("/diagnostics")
    except Exception as err:  # rosbags raises its own types on bad bytes
        out.append(f'<p class="note">The diagnostics do not decode: {_e(err)}</p>')
        return out
    seen: dict[str, dict] = {}
    for _, msg in msgs:
        for s in msg.status:
            entry = seen.setdefault(
                s.name, {"worst": 0, "count": 0, "last": None, "worst_msg": ""}
            )
            entry["count"] += 1
            if s.level >= entry["worst"] and s.level:
                entry["worst"], entry["worst_msg"] = s.level, s.message
            entry["last"] = s
    out.append(
        '<table id="diagnostics"><tr><th class="l">status</th><th>reports</th>'
        '<th class="l">worst level</th><th class="l">last message</th>'
        '<th class="l">last values</th></tr>'
    )
    for name, e in sorted(seen.items()):
        last = e["last"]
        worst = _LEVELS.get(e["worst"], e["worst"])
        if e["worst_msg"]:
            worst = f"{worst}: {e['worst_msg']}"
        values = ", ".join(f"{kv.key}={kv.value[:24]}" for kv in last.values)
        out.append(
            f'<tr><td class="l">{_e(name)}</td><td>{e["count"]}</td><td class="l">{_e(worst)}'
            f'</td><td class="l">{_e(last.message)}</td><td class="l">{_e(values)}</td></tr>'
        )
    out.append("</table>")
    return out


def _calibration(run_dir: Path) -> list[str]:
    found = [run_dir / n for n in CALIBRATION_NAMES if (run_dir / n).is_file()]
    if not found:
        return []
    out = ["<h2>Calibration</h2>"]
    for path in found:
        text = path.read_text(errors="replace")[:20000]
        out.append(f"<p>{_e(path.name)}:</p><pre>{_e(text)}</pre>")
    return out


def _limits(result: dict) -> list[str]:
    limits = result.get("limits")
    if not isinstance(limits, dict):
        return []
    rows = "".join(
        f'<tr><td class="l">{_e(k)}</td><td class="l">{_e(v)}</td></tr>' for k, v in limits.items()
    )
    return ["<h2>Limits in force</h2>", f'<table id="limits">{rows}</table>']


def run_result(run_dir: Path, run=None) -> tuple[dict, bool]:
    """A run's result: its ``result.json`` (what the trial said), or, when that is missing
    or not a result, the bag's own judgement (``run``, or analysed here); and whether it was
    judged here."""
    done = Path(run_dir) / "result.json"
    try:
        result = json.loads(done.read_text())
        if isinstance(result, dict) and isinstance(result.get("valid"), bool):
            return result, False
    except (OSError, ValueError):
        pass
    if run is None:
        from tendon_grasp_ros.analysis.run_analysis import analyze_run

        run = analyze_run(run_dir)
    return run.as_dict(), True


def trial_report_html(run_dir: Path, result: dict | None = None) -> str:
    """The report of the trial recorded in ``run_dir``: ``result`` (or its
    ``result.json``; without either, the bag's own judgement)."""
    from tendon_grasp_ros.analysis.run_analysis import analyze_run
    from tendon_grasp_ros.bag.reader import read_bag

    run_dir = Path(run_dir)
    run = analyze_run(run_dir)
    judged_here = False
    if result is None:
        result, judged_here = run_result(run_dir, run)
    body = [f"<h1>Grasp trial {_e(run_dir.name)}</h1>"]
    body += _verdict(result, judged_here)
    body += _quality_table(result)
    try:
        bag = read_bag(run_dir)
    except Exception as err:  # a bag that does not read: the verdict above says so too
        body.append(f'<p class="note">The bag does not read: {_e(err)}</p>')
        return _page(f"trial {run_dir.name}", body)
    parts = (
        lambda: _force_figure(run),
        lambda: _vertex_rows(bag, run, result),
        lambda: _tracking_figure(bag),
        lambda: _diagnostics(bag),
    )
    for part in parts:
        try:
            body += part()
        except Exception as err:  # one part that cannot be drawn does not lose the others
            body.append(f'<p class="note">This part could not be drawn: {_e(err)}</p>')
    body += _limits(result)
    body += _calibration(run_dir)
    notes = result.get("notes") or []
    if notes:
        body.append("<h2>Notes</h2><ul>" + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>")
    return _page(f"trial {run_dir.name}", body)


def write_trial_report(run_dir: Path, result: dict | None = None) -> Path:
    """Write ``report.html`` into ``run_dir`` (see :func:`trial_report_html`)."""
    path = Path(run_dir) / REPORT_NAME
    path.write_text(trial_report_html(run_dir, result), encoding="utf-8")
    return path


def runs_report_html(run_dirs: list[Path]) -> str:
    """The report of a set of runs (a campaign): the verdict of the set, the Fig. 9 / 10
    parity plots with their zero-intercept slopes beside the paper's, a row per run."""
    from tendon_grasp_ros.analysis.paper import PAPER
    from tendon_grasp_ros.analysis.run_analysis import zero_intercept_fit

    rows = []
    for d in run_dirs:
        d = Path(d)
        row = dict(run_result(d)[0])
        row["_dir"] = d
        rows.append(row)
    invalid = [r for r in rows if r.get("valid") is not True]
    body = [f"<h1>Grasp trials: {len(rows)} runs</h1>"]
    body += _verdict(
        {
            "valid": bool(rows) and not invalid,
            "reasons": [
                f"{r['_dir'].name}: invalid ({'; '.join(map(str, r.get('reasons') or []))})"
                for r in invalid
            ]
            or ([] if rows else ["no runs"]),
        },
        False,
    )
    valid = [r for r in rows if r.get("valid") is True]
    plt = _pyplot()
    fits = {}
    figs = []
    for key, (pk, mk), label in (
        ("quality", ("predicted_quality", "measured_quality"), "grasp quality (N)"),
        ("volume", ("predicted_volume_root", "measured_volume_root"), "volume^(1/d) (N)"),
    ):
        pts = [(r[pk], r[mk]) for r in valid if _finite(r.get(pk)) and _finite(r.get(mk))]
        if len(pts) < 2:
            figs.append(f'<p class="note">Fig. {9 if key == "quality" else 10}: fewer than two'
                        " valid runs, no fit.</p>")  # fmt: skip
            continue
        x, y = np.array(pts).T
        slope, r2 = zero_intercept_fit(x, y)
        fits[key] = (slope, r2, len(pts))
        fig, ax = plt.subplots(figsize=(4.6, 4.2))
        ax.scatter(x, y, s=14)
        hi = float(max(x.max(), y.max())) * 1.1
        ax.plot([0, hi], [0, hi], "k:", lw=0.8, label="measured = predicted")
        ax.plot([0, hi], [0, slope * hi], "tab:orange", label=f"fit slope {slope:.3f}")
        paper = PAPER["quality_slope" if key == "quality" else "volume_slope"]
        ax.plot([0, hi], [0, paper * hi], "tab:green", lw=0.8, label=f"paper {paper:.3f}")
        ax.set_xlabel(f"predicted {label}")
        ax.set_ylabel(f"measured {label}")
        ax.set_title(f"Fig. {9 if key == 'quality' else 10}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        figs.append(_figure(fig))
    body.append("<h2>Measured against predicted</h2>")
    body += figs
    body.append(
        '<table id="slopes"><tr><th class="l"></th><th>this set: slope</th><th>R²</th>'
        "<th>runs</th><th>paper: slope</th></tr>"
    )
    for key, paper_key in (("quality", "quality_slope"), ("volume", "volume_slope")):
        slope, r2, n = fits.get(key, (None, None, 0))
        body.append(
            f'<tr><td class="l">{key}</td><td>{_num(slope)}</td><td>{_num(r2)}</td>'
            f"<td>{n}</td><td>{_num(PAPER.get(paper_key))}</td></tr>"
        )
    body.append("</table>")
    body.append(
        '<h2>Runs</h2><table id="runs"><tr><th class="l">run</th><th class="l">grasp</th>'
        '<th class="l">design</th><th class="l">verdict</th><th>predicted quality (N)</th>'
        "<th>measured (N)</th><th>ratio</th></tr>"
    )
    for r in rows:
        report = r["_dir"] / REPORT_NAME
        name = _e(r["_dir"].name)
        link = f'<a href="{_e(report.as_uri())}">{name}</a>' if report.is_file() else name
        body.append(
            f'<tr><td class="l">{link}</td><td class="l">{_e(r.get("grasp"))}</td>'
            f'<td class="l">{_e(r.get("design"))}</td>'
            f'<td class="l">{"valid" if r.get("valid") is True else "INVALID"}</td>'
            f"<td>{_num(r.get('predicted_quality'))}</td><td>{_num(r.get('measured_quality'))}"
            f"</td><td>{_num(r.get('quality_ratio'))}</td></tr>"
        )
    body.append("</table>")
    return _page(f"{len(rows)} grasp trials", body)


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
