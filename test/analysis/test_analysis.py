"""Offline analysis of recorded runs against synthetic trials with known answers."""

import json

import numpy as np
import pytest

from tendon_grasp_ros.analysis.hold_validation import HoldRules, check_hold, reference_rate_hz
from tendon_grasp_ros.analysis.holds import hold_statistics, hold_windows
from tendon_grasp_ros.analysis.run_analysis import analyze_run, zero_intercept_fit
from tendon_grasp_ros.analysis.slices import force_slice
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.run_info import phase_marker
from tendon_grasp_ros.cli import main
from tendon_grasp_ros.experiment.synthetic import write_trial


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """Synthetic trials, each with the hold rules record a trial writes."""
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for name, kwargs in {
        "exact_1": {"grasp": "grasp_1"},
        "loss_1": {"grasp": "grasp_1", "efficiency": 0.7},
        "loss_2": {"grasp": "grasp_2", "efficiency": 0.7, "noise_n": 0.003},
        "cut": {"grasp": "grasp_1", "stop_in_last_hold": True},
        "no_markers": {"markers": False},
        "no_wrench": {"wrench_topic": False},
        "spoiled": {"grasp": "grasp_1", "spoiled_steps": (3, 40)},
        "saturated": {"grasp": "grasp_1", "saturated_steps": (7,)},
        "delayed": {"grasp": "grasp_1", "marker_delay_s": 0.25},
        "unstamped": {"grasp": "grasp_1", "stamped_markers": False, "marker_delay_s": 0.25},
    }.items():
        write_trial(root / name, **kwargs)
        out[name] = root / name
    return out


def test_exact_trial_measures_the_prediction(bags):
    run = analyze_run(bags["exact_1"])
    assert run.valid, run.reasons
    assert run.measured_quality == pytest.approx(run.prediction.quality, rel=1e-6)
    assert run.measured_volume == pytest.approx(run.prediction.volume, rel=1e-6)
    assert len(run.holds.windows) == 81  # 9 x 9 vertex pairs
    assert run.notes == [] and run.rejected_holds == []


def test_holds_off_their_setpoints_are_rejected_and_excluded(bags):
    run = analyze_run(bags["spoiled"])
    assert [h["step"] for h in run.rejected_holds] == [3, 40]
    assert all("f1_t1" in h["reasons"][0] for h in run.rejected_holds), run.rejected_holds
    assert run.excluded_steps == [3, 40] and len(run.holds.windows) == 79
    # 79 of 81 is above the 90 % threshold: valid, compared with the prediction of the
    # 79 pairs measured
    assert run.valid, run.reasons
    assert run.measured_quality == pytest.approx(run.reference_quality, rel=1e-6)
    strict = analyze_run(bags["spoiled"], rules=HoldRules(min_valid_fraction=1.0))
    assert not strict.valid and any("79 of 81" in r for r in strict.reasons)


def test_a_saturated_sample_rejects_its_hold(bags):
    run = analyze_run(bags["saturated"])
    assert [h["step"] for h in run.rejected_holds] == [7]
    assert "saturated" in run.rejected_holds[0]["reasons"][0]


def test_a_hold_is_counted_against_the_rate_before_it():
    """The reference rate is the mean rate of the last samples stamped before the hold:
    neither the samples of the hold nor the order they came in change it."""
    slow = np.arange(0.0, 10.0, 0.02)  # 50 Hz for 10 s
    fast = np.arange(10.0, 20.0, 0.01)  # then 100 Hz
    thin = np.arange(20.0, 22.0, 0.05)  # then 20 Hz
    stamps = np.concatenate([slow, fast, thin])
    assert reference_rate_hz(stamps, 20.0) == pytest.approx(100.0)  # the 400 before it
    assert reference_rate_hz(stamps, 20.0, n=2000) == pytest.approx(1499 / 19.99)
    assert reference_rate_hz(stamps, 10.0) == pytest.approx(50.0)
    shuffled = np.random.default_rng(3).permutation(stamps)
    assert reference_rate_hz(shuffled, 20.0) == reference_rate_hz(stamps, 20.0)
    assert reference_rate_hz(stamps, 0.03) is None  # 2 samples before it: no rate


def test_the_reference_rate_is_that_of_exactly_the_400_samples_before_the_hold():
    """Irregular stamps: the rate of the last 400 before the hold differs from that of the
    last 399 or 401 (or 200), so the count is the rule's and no other."""
    rng = np.random.default_rng(11)
    stamps = np.cumsum(rng.uniform(0.002, 0.018, 1000))
    start = stamps[-1] + 0.01
    last = stamps[-400:]
    assert reference_rate_hz(stamps, start) == pytest.approx(399 / (last[-1] - last[0]), 1e-12)
    for n in (200, 399, 401):
        other = stamps[-n:]
        assert (n - 1) / (other[-1] - other[0]) != pytest.approx(399 / (last[-1] - last[0]))


@pytest.mark.parametrize(("kept", "counts"), [(34, True), (33, False)])
def test_a_hold_is_allowed_one_sample_short_of_its_share(kept, counts):
    """At 100 Hz over the 0.7 s analysed, half the promised samples is 35; the rule allows
    one fewer (a window edge falls between two samples), so 34 count and 33 do not."""
    rules = HoldRules(settle_s=0.3)
    t = np.round(np.arange(0.0, 1.0, 0.01), 6)
    inside = np.flatnonzero(t >= 0.3)[:kept]
    stamps = np.concatenate([t[t < 0.3], t[inside]])
    reasons = check_hold(
        [(0.0, 1.0)], [2.0, 2.0], stamps, np.full((stamps.size, 2), 2.0), t, np.array([]),
        rules, tension_rate_hz=100.0, wrench_rate_hz=100.0,
    )  # fmt: skip
    assert (reasons == []) is counts, reasons


@pytest.mark.parametrize(("keep_every", "counts"), [(1, True), (2, True), (3, False)])
def test_a_hold_needs_half_the_samples_its_stream_promises(keep_every, counts):
    """A tension stream of 100 Hz that beats (every other sample missing) over a hold still
    measures it; one that keeps only every third sample has lost samples."""
    rules = HoldRules(settle_s=0.3)
    t = np.round(np.arange(0.0, 1.0, 0.01), 6)  # the hold: 0.3-1.0 s analysed
    kept = t[(np.arange(t.size) % keep_every == 0) | (t < 0.3)]
    tensions = np.full((kept.size, 2), 2.0)
    reasons = check_hold(
        [(0.0, 1.0)], [2.0, 2.0], kept, tensions, t, np.array([]), rules,
        tension_rate_hz=100.0, wrench_rate_hz=100.0,
    )  # fmt: skip
    if counts:
        assert reasons == []
    else:
        assert reasons == ["24 tension samples in 0.70 s, expected about 70 at 100 Hz"]
    # the JR3 likewise, by the same rule
    reasons = check_hold(
        [(0.0, 1.0)], [2.0, 2.0], t, np.full((t.size, 2), 2.0), kept, np.array([]), rules,
        tension_rate_hz=100.0, wrench_rate_hz=100.0,
    )  # fmt: skip
    assert (reasons == []) == counts, reasons


def test_holds_are_placed_on_stamps_not_on_receive_times(bags):
    # Every marker logged 0.25 s after its phase began (more than a 0.2 s ramp): on receive
    # times each hold would reach into its ramp-down; on the stamps the result is exact.
    run = analyze_run(bags["delayed"])
    assert run.valid, run.reasons
    assert run.measured_quality == pytest.approx(run.prediction.quality, rel=1e-6)
    # A bag whose markers carry no stamp times can only be placed on receive times: the
    # delay then spoils every hold, and the tension check says so.
    old = analyze_run(bags["unstamped"])
    assert any("receive times" in n for n in old.notes)
    assert not old.valid and len(old.rejected_holds) == 81


def test_known_loss_is_reproduced(bags):
    for name in ("loss_1", "loss_2"):
        run = analyze_run(bags[name])
        assert run.quality_ratio == pytest.approx(0.7, abs=0.01), name
        assert run.volume_root(True) / run.volume_root(False) == pytest.approx(0.7, abs=0.01)


def test_step_cut_short_is_reported_and_left_out(bags):
    run = analyze_run(bags["cut"])
    assert run.ok and not run.valid
    assert len(run.holds.windows) == 80
    assert any("cut short" in n for n in run.notes)
    assert any("no 'done' marker" in r for r in run.reasons)


def test_missing_markers_and_topic_are_reported(bags):
    for name, words in (("no_markers", "/experiment/phase"), ("no_wrench", "/jr3/wrench")):
        run = analyze_run(bags[name])
        assert not run.ok and not run.valid
        assert any(words in n for n in run.reasons), run.reasons


def test_truncated_file_reads_up_to_the_cut(bags, tmp_path):
    write_trial(tmp_path / "small_chunks", chunk_size_bytes=1 << 14)
    data = (tmp_path / "small_chunks" / "small_chunks_0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    bag = read_bag(cut)
    assert bag.truncated
    full = read_bag(tmp_path / "small_chunks")
    assert 0 < bag.count("/jr3/wrench") < full.count("/jr3/wrench")
    run = analyze_run(cut)
    assert not run.valid and any("truncated" in n for n in run.reasons)


def test_analyze_exits_non_zero_on_a_bag_cut_at_half(tmp_path, capsys):
    write_trial(tmp_path / "whole", chunk_size_bytes=1 << 14)
    data = (tmp_path / "whole" / "whole_0.mcap").read_bytes()
    cut = tmp_path / "half.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert main(["analyze", str(cut)]) == 1
    captured = capsys.readouterr()
    assert "INVALID" in captured.out and "INVALID" in captured.err
    assert main(["analyze", str(cut), "--json"]) == 1
    row = json.loads(capsys.readouterr().out)["runs"][0]
    assert row["valid"] is False and row["reasons"]


def test_hold_windows_and_statistics_by_hand():
    s = 10**9
    markers = [
        (0, phase_marker(0, "ramp_up", (0, 0))),
        (1 * s, phase_marker(0, "hold", (0, 0))),
        (3 * s, phase_marker(0, "ramp_down", (0, 0))),
        (4 * s, "not json"),
        (5 * s, phase_marker(1, "hold", (0, 1))),
    ]
    report = hold_windows(markers)
    assert [(w.step, w.start_s, w.end_s) for w in report.windows] == [(0, 1.0, 3.0)]
    assert report.incomplete_steps == [1] and report.bad_markers == 1
    t = np.arange(0, 4 * s, s // 10) * 1e-9
    W = np.outer(t, np.ones(6))
    stats = hold_statistics(t, W, list(report.holds().values()), settle_s=1.0)
    # samples at 2.0 .. 2.9 s: mean 2.45
    assert np.allclose(stats.mean, 2.45) and stats.samples.tolist() == [10]


def test_zero_intercept_fit_by_hand():
    slope, r2 = zero_intercept_fit([1, 2, 3], [0.7, 1.4, 2.1])
    assert slope == pytest.approx(0.7) and r2 == pytest.approx(1.0)
    # y = 1, 2, 4 on x = 1, 2, 3: b = 17/14, residuals -3/14, -6/14, 5/14 (sum of squares
    # 5/14); about the mean 7/3 the total is 14/3: R^2 = 1 - 15/196 = 181/196 (centred, as
    # the paper's regressions are reported; uncentred, about zero, it would be 289/294)
    slope, r2 = zero_intercept_fit([1, 2, 3], [1, 2, 4])
    assert slope == pytest.approx(17 / 14, rel=1e-12)
    assert r2 == pytest.approx(181 / 196, rel=1e-12)
    slope, _ = zero_intercept_fit([1, 1], [0, 2])
    assert slope == pytest.approx(1.0)
    with pytest.raises(ValueError, match="at least 2"):
        zero_intercept_fit([1], [1])


def test_force_slice_of_a_box():
    # A box in force space with torques zero: its torque-zero slice is the box itself.
    box = np.array([[x, y, z, 0, 0, 0] for x in (-1, 2) for y in (-1, 1) for z in (-3, 1)])
    basis = np.eye(6)[:, :3]
    pts = force_slice(box, basis, 0.02)
    assert pts is not None and len(pts) == 8
    assert np.allclose(np.sort(pts[:, 0])[[0, -1]], [-1, 2])


def test_analyze_command(bags, tmp_path, capsys):
    runs = [str(bags[k]) for k in ("loss_1", "loss_2", "no_wrench")]
    csv = tmp_path / "runs.csv"
    plots = tmp_path / "plots"
    # the run without a wrench topic is invalid: exit 1, and it is left out of the fit
    assert main(["analyze", *runs, "--json", "--csv", str(csv), "--plots", str(plots)]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["summary"]["runs_analysed"] == 2
    assert out["summary"]["runs_invalid"] == [runs[2]]
    assert out["summary"]["quality_slope"] == pytest.approx(0.7, abs=0.01)
    assert out["summary"]["volume_slope"] == pytest.approx(0.7, abs=0.01)
    assert csv.read_text().count("\n") == 4
    names = {p.name for p in plots.iterdir()}
    assert {"fig9_quality_parity.png", "fig10_volume_parity.png"} <= names
    # and the measured quality on what each run's own calibration predicts
    assert "calibrated_quality_parity.png" in names
    assert any(n.startswith("force_portion_") for n in names)
    assert main(["analyze", *runs[:2]]) == 0
    assert "note:" not in capsys.readouterr().out


def test_a_uniform_loss_is_calibrated_back(bags):
    """The synthetic runs lose 30 % of every wrench: every tendon's efficiency is 0.7, no
    contact moved, the sensor not turned, and the calibrated prediction is the measurement."""
    from tendon_grasp_ros.analysis.calibration import calibrate_run, combine, run_data
    from tendon_grasp_ros.design.study import load_study

    data = run_data(bags["loss_1"], load_study())
    c = calibrate_run(data)
    # a tendon the plan never pulls above the pretension cannot be calibrated: it says so
    pulled = np.abs(data.tensions_n).max(axis=0) > 1e-9
    assert 0 < pulled.sum() < len(pulled)
    assert np.all(np.isinf(c.efficiencies.ci95[~pulled]))
    np.testing.assert_allclose(c.efficiencies.value[pulled], 0.7, atol=0.01)
    assert np.all(c.efficiencies.ci95[pulled] < 0.01)
    assert set(combine([c]).tendon_efficiencies["naive_2n"]) == {
        n for n, k in zip(data.tendon_names, pulled) if k
    }  # the file keeps only what was measured
    np.testing.assert_allclose(c.contact_offsets_m.value, 0.0, atol=2e-4)
    np.testing.assert_allclose(c.jr3_rotation_deg.value, 0.0, atol=0.2)
    assert c.calibrated_quality == pytest.approx(c.measured_quality, rel=0.02)


def test_fast_wrench_decoding_matches_rosbags(bags):
    from tendon_grasp_ros.bag.cdr import wrench_stamped_values

    bag = read_bag(bags["loss_2"])
    for (_, data), (_, msg) in zip(bag.messages["/jr3/wrench"][:50], bag.decode("/jr3/wrench")):
        w = msg.wrench
        expected = (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z)
        assert wrench_stamped_values(data) == expected


def test_reading_a_subset_of_topics_still_counts_all(bags):
    full = read_bag(bags["exact_1"])
    part = read_bag(bags["exact_1"], ["/experiment/phase"])
    assert part.messages.get("/jr3/wrench", []) == []
    assert part.count("/jr3/wrench") == full.count("/jr3/wrench") > 0
    assert part.messages["/experiment/phase"] == full.messages["/experiment/phase"]
