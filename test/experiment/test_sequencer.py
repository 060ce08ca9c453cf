"""The trial sequencer against a scripted rig: every way a trial can go wrong ends it
aborted with its reason, and a spoiled hold is run again."""

import json
import math

import numpy as np
import pytest

from tendon_grasp_ros.analysis.hold_validation import HoldRules
from tendon_grasp_ros.analysis.holds import hold_windows
from tendon_grasp_ros.analysis.run_analysis import judge_holds
from tendon_grasp_ros.experiment.plan import PlanStep, TrialPlan
from tendon_grasp_ros.experiment.plan_walker import PlanWalker
from tendon_grasp_ros.experiment.sequencer import (
    CLOCK_FAULT_TAIL_WALL_S,
    GRAPH_TAIL_S,
    LAG_GRACE_S,
    SESSION_STATE_GRACE_S,
    SupervisionRules,
    TrialSequencer,
)

DT = 0.01
NAMES = ["a", "b"]
#: the set-point session a scripted controller's enable answer opens
SESSION = "session-0123456789abcdef"


def plan(steps: int = 4) -> TrialPlan:
    return TrialPlan(
        tendon_names=NAMES,
        steps=[PlanStep((k, 0), [2.0 + k, 3.0], [0.0] * 6) for k in range(steps)],
        pretension_n=1.0,
        ramp_up_s=0.2,
        hold_s=0.6,
        ramp_down_s=0.2,
        ceilings_n=[20.0, 20.0],
    )


class ScriptedRig:
    """Answers the sequencer's requests and streams what a healthy rig streams; ``spoil``
    and ``silence`` change it from a given time on."""

    def __init__(self, seq: TrialSequencer) -> None:
        self.seq = seq
        self.enabled = False
        self.fault = None
        self.tension_error = lambda t, step: 0.0
        self.drop_tension = lambda t: False  # a tension sample not sent (a busy machine)
        self.streams_from = {"tension": 0.0, "wrench": 0.0}
        self.silent_after = {"tension": np.inf, "wrench": np.inf, "cycles": np.inf}
        self.saturated = lambda t: False
        self.at_once: list[bool] = []  # what on_saturated answered, sample by sample
        self.graph: list[str] = []
        self.enable_ok = True
        self.markers: list[dict] = []
        self.setpoints = np.ones(len(NAMES))
        self.cycle_every = lambda t: 1
        self.stall = (np.inf, np.inf)
        self.backlog: list[float] = []
        self.requests: list[tuple[float, str]] = []
        self.session_open = False
        self.tares, self.tared_at, self.filter_stage = 3, 12.0, 4  # a JR3 tared before
        self.stale_jr3_state = False
        self.enable_answer: str | None = None  # None: a controller's answer, with SESSION
        #: the engine's wall clock at simulated time t (None: not given, as the lockstep
        #: engine gives none); by default the rig runs in real time
        self.wall = lambda t: t
        #: the pre-flight's checks, answered to a pre-flight request (None: never answered)
        self.preflight_checks: list[dict] | None = [{"name": "can_bus", "ok": True}]

    def state(self, t: float) -> None:
        self.seq.on_controller_state(
            t,
            {
                "enabled": self.enabled,
                "fault": self.fault,
                "rig_id": "scripted",
                "session_open": self.enabled and self.session_open,
            },
        )

    def run(self, t_end: float = 60.0, events=()) -> float:
        """Step at 100 Hz until the trial finishes (or ``t_end``); returns the end time."""
        seq, t = self.seq, 1000.0
        events = sorted(events, key=lambda e: e[0])
        self.state(t)
        seq.start(t)
        while t < 1000.0 + t_end:
            while events and t - 1000.0 >= events[0][0]:
                events.pop(0)[1](self, t)
            seq.on_graph(t, self.graph, "scripted")
            stalled = self.stall[0] <= t - 1000.0 < self.stall[1]
            if stalled:  # this process held up: the rig goes on, nothing is read, no tick
                self.backlog.append(t)
                t = round(t + DT, 6)
                continue
            if self.backlog:  # the timer fires first, then what came meanwhile is read
                assert not seq.tick(t, self.wall(t)).finished
                for tb in self.backlog:
                    seq.on_tension(t, tb, self.setpoints)
                    seq.on_wrench(t, tb)
                    seq.on_controller_cycle(t, tb)
                self.backlog = []
            k = round((t - 1000.0) / DT)
            if t < 1000.0 + self.silent_after["cycles"] and k % self.cycle_every(t - 1000.0) == 0:
                seq.on_controller_cycle(t, t)
            if t < 1000.0 + self.silent_after["tension"] and not self.drop_tension(t - 1000.0):
                step = seq.walker.order[seq.walker.slot] if 0 <= seq.walker.slot < len(
                    seq.walker.order
                ) else -1  # fmt: skip
                err = self.tension_error(t - 1000.0, step)
                seq.on_tension(t, t, self.setpoints + np.array([err, 0.0]))
            if self.streams_from["wrench"] <= t - 1000.0 < self.silent_after["wrench"]:
                if self.saturated(t - 1000.0):
                    self.at_once.append(seq.on_saturated(t, t))
                else:
                    seq.on_wrench(t, t)
            out = seq.tick(t, self.wall(t))
            self.setpoints = out.tick.setpoints_n
            self.markers += [json.loads(m) for m in out.markers]
            for what in out.requests:
                self.requests.append((t - 1000.0, what))
                if what == "disable":
                    self.enabled = False
                    seq.on_disable_result(t, True, "disabled")
                    self.state(t)
                if what == "preflight":
                    if self.preflight_checks is not None:
                        seq.on_preflight_result(t, self.preflight_checks)
                    continue
                if what == "enable" and self.enable_ok is None:
                    continue  # never answered
                if what == "enable":
                    self.enabled = self.session_open = self.enable_ok
                    answer = f"enabled: session {SESSION}" if self.enable_ok else "no"
                    seq.on_enable_result(t, self.enable_ok, self.enable_answer or answer)
                    self.state(t)
                elif what == "release":
                    self.session_open = False
                    seq.on_release_result(t, True, f"released {SESSION}")
                    self.state(t)
                elif what == "tare":
                    stale = (self.tares, self.tared_at)
                    # the rig's stamp of its tare 40 ms ahead of this node's lagging clock
                    self.tares, self.tared_at = self.tares + 1, t + 0.04
                    seq.on_tare_result(t, True, "tared")
                    if self.stale_jr3_state:  # one published before the tare, late
                        self.tares, self.tared_at, fresh = *stale, (self.tares, self.tared_at)
                        jr3_state(self, t)
                        self.tares, self.tared_at = fresh
            if out.finished:
                return t - 1000.0
            t = round(t + DT, 6)
        raise AssertionError("the trial did not finish")


def make(steps: int = 4, preflight=False, override=False, **rules):
    hold_rules = HoldRules(
        **{k: rules.pop(k) for k in list(rules) if k in HoldRules.__dataclass_fields__}
    )
    seq = TrialSequencer(
        PlanWalker(plan(steps)),
        hold_rules,
        SupervisionRules(settle_s=0.2, graph_stable_s=0.1, **rules),
        require_rig=True,
        preflight=preflight,
        preflight_override=override,
    )
    return seq, ScriptedRig(seq)


def test_an_undisturbed_trial_runs_every_hold_once_and_is_done():
    seq, rig = make()
    rig.run()
    assert seq.stage == "done" and seq.reasons == []
    assert seq.accepted_holds == {0: 1, 1: 1, 2: 1, 3: 1}
    assert seq.rejected_holds == [] and seq.walker.order == [0, 1, 2, 3]
    holds = [m for m in rig.markers if m["phase"] == "hold"]
    assert [m["step"] for m in holds] == [0, 1, 2, 3]
    assert all("t" in m for m in rig.markers)


def test_the_trial_carries_its_session_and_releases_it_at_the_end():
    """Set-points follow the session the enable answer opened; a trial that ends done
    releases it (the tendons stay at the pretension, no later set-point is followed)."""
    seq, rig = make()
    rig.run()
    assert seq.stage == "done" and seq.setpoint_session == SESSION
    assert [w for _, w in rig.requests] == ["enable", "tare", "release"]
    assert not rig.session_open


def test_an_enable_answer_without_a_session_aborts_before_anything_is_driven():
    """A controller that answers enabled but names no session would refuse every set-point
    of the trial: the trial is aborted at once (and disables what it enabled)."""
    seq, rig = make()
    rig.enable_answer = "enabled"
    rig.run()
    assert seq.stage == "aborted" and "carries no set-point session" in seq.reasons[0]
    assert "disable" in [w for _, w in rig.requests] and seq.setpoint_session is None
    assert seq.accepted_holds == {}


def end_session(rig: ScriptedRig, t: float) -> None:
    rig.session_open = False  # the controller stopped following the trial (it lapsed)
    rig.state(t)


def test_a_session_the_controller_ended_mid_trial_aborts():
    seq, rig = make()
    rig.run(events=[(2.5, end_session)])
    assert seq.stage == "aborted"
    assert "ended this trial's set-point session" in seq.reasons[0], seq.reasons


def test_a_state_from_before_the_enable_is_not_taken_for_an_ended_session():
    """A controller state published just before the enable (no session yet) may arrive
    after its answer: within SESSION_STATE_GRACE_S it is not judged."""
    seq, rig = make()
    enabled_at = []

    def stale_state(rig: ScriptedRig, t: float) -> None:
        if not enabled_at and rig.enabled:
            enabled_at.append(t)
            seq.on_controller_state(
                t, {"enabled": True, "fault": None, "rig_id": "scripted", "session_open": False}
            )
            seq.tick(t)
            rig.state(t + SESSION_STATE_GRACE_S / 2)

    rig.run(events=[(k * DT, stale_state) for k in range(1, 150)])
    assert enabled_at and seq.stage == "done", seq.reasons


def jr3_state(rig: ScriptedRig, t: float) -> None:
    rig.seq.on_jr3_state(
        t,
        {
            "rig_id": "scripted",
            "tares": rig.tares,
            "tared_at_s": rig.tared_at,
            "filter_stage": rig.filter_stage,
        },
    )


def every_second(action, start: float = 0.05, end: float = 30.0):
    return [(start + k, action) for k in range(int(end - start))]


def test_the_trials_own_tare_is_not_taken_for_another():
    """The JR3's states before and after the trial's tare (its count one up, its stamp
    before the answer) let the trial run to its end."""
    seq, rig = make()
    rig.stale_jr3_state = True
    rig.run(events=every_second(jr3_state))
    assert seq.stage == "done", seq.reasons
    assert rig.tares == 4


@pytest.mark.parametrize("what", ["tare", "filter"])
def test_a_tare_or_filter_change_by_another_mid_trial_aborts(what):
    """Someone calls /jr3_node/bias (or sets its filter_stage) during the trial: the zero
    (or the filter) of every later hold is not the trial's; aborted, with that reason."""
    seq, rig = make()

    def meddle(rig: ScriptedRig, t: float) -> None:
        if what == "tare":
            rig.tares += 1
            rig.tared_at = t
        else:
            rig.filter_stage = 2
        jr3_state(rig, t)

    rig.run(events=[*every_second(jr3_state, end=2.0), (2.5, meddle)])
    assert seq.stage == "aborted"
    said = "tared again" if what == "tare" else "filter stage changed from 4 to 2"
    assert said in seq.reasons[0], seq.reasons


def fault(rig: ScriptedRig, t: float) -> None:
    rig.fault, rig.enabled = "emergency stop requested", False
    rig.state(t)


def test_a_latched_fault_aborts_at_the_next_tick_with_its_reason():
    seq, rig = make()
    rig.run(events=[(1.7, fault)])
    assert seq.stage == "aborted"
    assert seq.reasons == ["controller fault: emergency stop requested"]
    first = next(m for m in rig.markers if m["phase"] == "aborted")
    assert first["reasons"] == seq.reasons
    assert 0 <= first["t"] - 1001.7 <= DT + 1e-9  # decided at the tick after the news
    assert rig.markers[-1]["phase"] == "aborted"  # the ramp to the pretension ended too


@pytest.mark.parametrize(
    "stream, words",
    [("tension", "no /tendons/tension sample"), ("wrench", "no /jr3/wrench sample")],
)
def test_a_silent_stream_aborts_after_the_liveness_limit(stream, words):
    seq, rig = make(liveness_periods=20)
    rig.silent_after[stream] = 1.5
    end_of_stream = None

    def note(r, t):
        nonlocal end_of_stream
        end_of_stream = t

    rig.run(events=[(1.5, note)])
    assert seq.stage == "aborted" and words in seq.reasons[0], seq.reasons
    aborted_at = next(m["t"] for m in rig.markers if m["phase"] == "aborted")
    last_sample = end_of_stream - DT
    assert 0.2 - 1e-6 <= aborted_at - last_sample <= 0.2 + 2 * DT


def test_a_starved_controller_aborts():
    seq, rig = make(min_controller_rate_fraction=0.5)
    rig.cycle_every = lambda t: 1 if t < 1.0 else 3  # from 1 s on at a third of its rate
    rig.run()
    assert seq.stage == "aborted" and "tension controller ran at" in seq.reasons[0]


def test_a_late_tick_is_not_a_dead_rig():
    """The experiment itself held up for 0.5 s (longer than the liveness limit): at its
    next tick the samples it missed are still unread; it judges the rig after reading them."""
    seq, rig = make(liveness_periods=20)
    rig.stall = (1.5, 2.0)
    rig.run()
    assert seq.stage == "done" and seq.reasons == []


def rig_clock(behind_s: float, given_up_s: float = 0.0, factor: float = 1.0, limit_s=0.05):
    """A /sim_rig/state event: the simulated clock ``behind_s`` behind the wall clock, and
    ``given_up_s`` given up since the rig was ready."""
    state = {
        "real_time_factor": factor,
        "behind_s": behind_s,
        "given_up_s": given_up_s,
        "clock_lag_limit_s": limit_s,
    }
    return lambda r, t: r.seq.on_rig_clock(t, state)


def test_a_simulated_rig_that_gives_time_up_during_the_trial_aborts_it():
    seq, rig = make()
    # time given up before the trial began (a busy start-up) is not the trial's
    rig.run(events=[(0.0, rig_clock(0.0, given_up_s=0.6)), (1.5, rig_clock(0.0, 1.2))])
    assert seq.stage == "aborted" and len(seq.reasons) == 1, seq.reasons
    assert "gave up 0.600 s during the trial" in seq.reasons[0], seq.reasons
    assert "did not keep up" in seq.reasons[0]
    first = next(m for m in rig.markers if m["phase"] == "aborted")
    assert 0 <= first["t"] - 1001.5 <= DT + 1e-9


def test_a_lag_beyond_the_limit_for_over_a_second_aborts():
    seq, rig = make()
    rig.run(events=[(1.0, rig_clock(0.08)), (1.5, rig_clock(0.07)), (2.0, rig_clock(0.09))])
    assert seq.stage == "aborted" and len(seq.reasons) == 1, seq.reasons
    assert "90 ms behind the wall clock for over 1 s" in seq.reasons[0], seq.reasons
    first = next(m for m in rig.markers if m["phase"] == "aborted")
    assert 1 + LAG_GRACE_S < first["t"] - 1000.0 <= 1 + LAG_GRACE_S + 2 * DT


def test_a_hiccup_caught_up_on_or_faster_than_real_time_is_no_lag():
    # behind beyond the limit for less than a second each time: caught up
    seq, rig = make()
    hiccups = [(1.0, rig_clock(0.3)), (1.8, rig_clock(0.01)), (2.0, rig_clock(0.2))]
    rig.run(events=[*hiccups, (2.9, rig_clock(0.0))])
    assert seq.stage == "done" and seq.reasons == []
    # faster than real time the factor is an upper bound: no wall-clock claim to break
    seq, rig = make()
    rig.run(events=[(0.0, rig_clock(0.0, factor=4.0)), (1.0, rig_clock(2.0, 3.0, factor=4.0))])
    assert seq.stage == "done" and seq.reasons == []
    # the rig's own limit is the one applied
    seq, rig = make()
    slow = [(t, rig_clock(0.02, limit_s=0.01)) for t in (1.0, 1.5, 2.0, 2.5)]
    rig.run(events=[(0.0, rig_clock(0.0, limit_s=0.01)), *slow])
    assert seq.stage == "aborted" and "limit 10 ms" in seq.reasons[0], seq.reasons


def test_a_disabled_controller_aborts():
    def disable(r, t):
        r.enabled = False
        r.state(t)

    seq, rig = make()
    rig.run(events=[(1.5, disable)])
    assert seq.reasons == ["the tension controller was disabled during the trial"]


def test_a_refused_enable_aborts_before_anything_ran():
    seq, rig = make()
    rig.enable_ok = False
    rig.run()
    assert seq.stage == "aborted" and "refused to enable" in seq.reasons[0]
    assert [m["phase"] for m in rig.markers] == ["aborted"]


def test_an_unanswered_enable_aborts():
    seq, rig = make()
    rig.enable_ok = None
    rig.run()
    assert seq.reasons == ["no answer to the enable request in 10.0 s"]


def test_a_second_rig_refuses_the_start_and_aborts_a_running_trial():
    seq, rig = make()
    rig.graph = ["more than one publisher of /jr3/wrench: /jr3_node, /jr3_node"]
    rig.run()
    assert seq.reasons == [
        "start refused: more than one publisher of /jr3/wrench: /jr3_node, /jr3_node"
    ]
    assert not rig.enabled  # never enabled

    def second(r, t):
        r.graph = ["more than one rig on the graph: rig ids a, b"]

    seq, rig = make()
    rig.run(events=[(2.0, second)])
    assert seq.stage == "aborted" and "rig ids a, b" in seq.reasons[0]


def test_a_second_clock_ahead_of_the_rigs_is_caught_after_the_plan_it_skipped():
    """Without a wall clock (as the lockstep engine ticks): a second rig started later at
    half real time has its /clock seconds ahead of the trial's rig. One tick on it runs the
    plan to its end at once; the next, on the trial's rig, goes back: the trial is aborted
    in its tail, and the second rig named there."""

    def ahead(r, t):
        r.seq.tick(t + 30.0)

    def named(r, t):
        r.graph = ["more than one publisher of /clock (2)"]

    seq, rig = make()
    rig.run(events=[(1.5, ahead), (1.6, named)])
    assert seq.stage == "aborted"
    assert seq.reasons[0].startswith("the clock went back by 30.0"), seq.reasons
    assert "rig graph: more than one publisher of /clock (2)" in seq.reasons, seq.reasons


def test_a_clock_that_jumps_ahead_of_the_wall_clock_aborts_before_the_plan_steps_there():
    """With the wall clock (the nodes engine, here in real time): a tick 30 s ahead of the
    last one within the same 10 ms of wall time aborts at that tick, and its set-points are
    the abort's ramp from where the plan was, not the plan's 30 s on (the steps it would
    have skipped are never commanded)."""
    seen = {}

    def ahead(r, t):
        before = np.array(r.setpoints)
        out = r.seq.tick(t + 30.0, r.wall(t))
        seen["before"], seen["at_jump"], seen["aborted"] = (
            before,
            out.tick.setpoints_n,
            out.aborted,
        )

    seq, rig = make()
    rig.run(events=[(1.5, ahead)])
    assert seq.stage == "aborted"
    first = seq.reasons[0]
    assert first.startswith("the clock jumped ahead by 30.01"), seq.reasons
    assert first.endswith(" s in 0.010 s of wall time (more than one /clock?)"), first
    assert seen["aborted"] == (first,)
    assert np.all(np.asarray(seen["at_jump"]) <= seen["before"] + 1e-9), seen
    held = [m.get("step") for m in rig.markers if m.get("phase") == "hold"]
    assert max(held, default=-1) <= 0, held  # no later step was reached


def catching_up(t: float) -> float:
    """The wall clock of a rig at x1 that catches up on a hiccup: twice real time for 2 s of
    its time (from 1.5 s of the scripted rig's run on)."""
    if t < 1001.5:
        return t
    return 1001.5 + min(t - 1001.5, 2.0) / 2 + max(t - 1003.5, 0.0)


@pytest.mark.parametrize(
    ("factor", "wall"),
    [
        (1.0, lambda t: t),  # real time
        (8.0, lambda t: t / 8.0),  # a rig at x8
        # catching up after a hiccup: twice real time for a second
        (
            1.0,
            lambda t: t if t < 1001.5 else 1001.5 + min(t - 1001.5, 2.0) / 2 + max(t - 1003.5, 0),
        ),
        (math.inf, lambda t: t * 1e-3),  # a rig as fast as possible: no bound
    ],
    ids=["x1", "x8", "catching-up", "as-fast-as-possible"],
)
def test_a_clock_running_ahead_as_a_rig_does_is_no_jump(factor, wall):
    """The process held up for 2 s of the rig's time (its ticks missed, the clock went on):
    the tick after it is far ahead of the last one, but not of the wall clock."""
    seq, rig = make()
    rig.wall = wall
    rig.stall = (1.5, 3.5)
    seq.on_rig_clock(1000.0, {"rig_id": "scripted", "real_time_factor": factor})
    rig.run()
    assert not any("jumped" in r or "went back" in r for r in seq.reasons), seq.reasons


@pytest.mark.parametrize(("ahead_s", "caught"), [(30.0, True), (6.0, False)])
def test_the_jump_bound_scales_with_the_rigs_factor(ahead_s, caught):
    """At x8 a rig may run 8 s ahead of a stalled wall clock's second (and twice its factor
    after a hiccup): 30 s in no wall time is a jump, 6 s is not (its went-back is caught by
    the next tick instead)."""

    def ahead(r, t):
        r.seq.tick(t + ahead_s, r.wall(t))

    seq, rig = make()
    rig.wall = lambda t: t / 8.0
    seq.on_rig_clock(1000.0, {"rig_id": "scripted", "real_time_factor": 8.0})
    rig.run(events=[(1.5, ahead)])
    assert seq.reasons[0].startswith("the clock jumped ahead" if caught else "the clock went back")


def test_two_clocks_alternating_give_one_reason_and_the_tail_runs_on_the_rigs_time():
    """A second rig's /clock 30 s ahead interleaved with the trial rig's for half a second:
    every other tick jumps ahead. The trial is aborted at the first, with one reason (not one
    per tick); the jumped ticks count at the rig's time, so the rig's own ticks do not go
    back and the trial ends on the rig's time (not 30 s later, when the rig's clock would
    reach the jumped one)."""

    def second(r, t):
        r.seq.tick(t + 30.0, r.wall(t))

    seq, rig = make()
    end = rig.run(events=[(1.5 + 0.01 * k, second) for k in range(50)])
    assert seq.stage == "aborted"
    assert [r for r in seq.reasons if "clock" in r] == [seq.reasons[0]], seq.reasons
    assert seq.reasons[0].startswith("the clock jumped ahead by 30.01"), seq.reasons
    assert end < 1.5 + GRAPH_TAIL_S + 5.0, end


def test_a_second_clock_behind_that_stops_does_not_hold_the_trial():
    """A second /clock 10 s behind the rig's ticks for half a second, then stops: its ticks
    go back, the rig's jump ahead of them; which clock is the rig's is not known, and the
    trial ends within CLOCK_FAULT_TAIL_WALL_S of wall time of the first fault, on either."""

    def behind(r, t):
        r.seq.tick(t - 10.0, r.wall(t))

    seq, rig = make()
    end = rig.run(events=[(1.5 + 0.01 * k, behind) for k in range(50)])
    assert seq.stage == "aborted"
    assert seq.reasons[0].startswith("the clock went back by 9.99"), seq.reasons
    assert 1.5 + CLOCK_FAULT_TAIL_WALL_S - 0.05 <= end <= 1.5 + CLOCK_FAULT_TAIL_WALL_S + 0.05


def test_a_graph_problem_in_the_tail_of_a_finished_plan_is_a_reason():
    seq, rig = make()
    done_at = []

    def watch(r, t):  # the plan done, the trial still recording its tail
        if seq.stage == "tail" and not done_at:
            done_at.append(t)
            r.graph = ["more than one rig on the graph: rig ids other, scripted"]

    rig.run(events=[(0.01 * k, watch) for k in range(6000)])
    assert done_at, "the trial never reached its tail"
    assert seq.stage == "aborted"
    assert seq.reasons == ["rig graph: more than one rig on the graph: rig ids other, scripted"]


def test_a_clock_that_goes_back_aborts_and_waits_to_name_the_second_rig():
    """A second rig's /clock makes the time go back: the trial aborts at once, then stays
    GRAPH_TAIL_S in its tail so that the graph check can name the other rig."""

    def second_clock(r, t):
        r.seq.tick(t - 0.8)

    def named(r, t):
        r.graph = ["more than one rig on the graph: rig ids other, scripted"]

    seq, rig = make()
    end = rig.run(events=[(1.5, second_clock), (2.5, named)])
    assert seq.stage == "aborted"
    assert seq.reasons[0] == "the clock went back by 0.790 s (more than one /clock?)"
    assert any("rig ids other, scripted" in r for r in seq.reasons[1:]), seq.reasons
    assert end >= 1.5 + GRAPH_TAIL_S - 1.0  # (the tail counts from the time that went back)


def test_a_rig_that_never_comes_up_is_reported():
    seq, rig = make(rig_wait_s=1.0)
    rig.graph = ["no publisher of /tendons/tension"]
    rig.run()
    assert "did not come up in 1 s" in seq.reasons[0]
    assert "no publisher of /tendons/tension" in seq.reasons[0]


def test_the_motors_are_enabled_only_once_the_jr3_streams_too():
    """A JR3 whose stream starts after the controller's (its node activated with the trial)
    is waited for; one that never streams is reported, and nothing was enabled."""
    seq, rig = make()
    rig.streams_from["wrench"] = 0.5
    rig.run()
    assert seq.state == "done", seq.reasons
    enabled_at = next(t for t, what in rig.requests if what == "enable")
    assert enabled_at >= 0.5
    seq, rig = make(rig_wait_s=1.0)
    rig.streams_from["wrench"] = np.inf
    rig.run()
    assert "did not come up in 1 s" in seq.reasons[0] and "no /jr3/wrench" in seq.reasons[0]
    assert not any(what == "enable" for _, what in rig.requests), rig.requests


def test_a_hold_off_its_setpoint_is_rejected_and_run_again():
    seq, rig = make()
    first = []

    def error(t, step):  # the first hold of step 1 only
        if step == 1 and not first:
            return 2.0 if seq.walker.attempt == 1 else 0.0
        return 0.0

    rig.tension_error = error
    rig.run()
    assert seq.stage == "done" and seq.reasons == []
    assert [(h["step"], h["attempt"]) for h in seq.rejected_holds] == [(1, 1)]
    assert "a 2.000 N" in seq.rejected_holds[0]["reasons"][0]
    assert seq.walker.order == [0, 1, 1, 2, 3]
    assert seq.accepted_holds[1] == 2
    assert [m.get("attempt") for m in rig.markers if m["step"] == 1][-1] == 2


def test_a_hold_that_stays_spoiled_is_excluded_after_its_retries():
    seq, rig = make(max_retries=2)
    rig.tension_error = lambda t, step: 2.0 if step == 2 else 0.0
    rig.run()
    assert seq.walker.order == [0, 1, 2, 2, 2, 3]
    assert [h["attempt"] for h in seq.rejected_holds] == [1, 2, 3]
    assert seq.excluded_steps == [2] and seq.stage == "done"


def record_streams(seq: TrialSequencer) -> dict[str, list]:
    """What the sequencer is fed, as a recording of the run would hold it."""
    rec: dict[str, list] = {"tension": [], "values": [], "wrench": [], "saturated": []}
    on_tension, on_wrench, on_saturated = seq.on_tension, seq.on_wrench, seq.on_saturated

    def tension(now, stamp, values):
        rec["tension"].append(stamp)
        rec["values"].append(np.array(values, dtype=float))
        on_tension(now, stamp, values)

    def wrench(now, stamp):
        rec["wrench"].append(stamp)
        on_wrench(now, stamp)

    def saturated(now, stamp):
        rec["saturated"].append(stamp)
        return on_saturated(now, stamp)

    seq.on_tension, seq.on_wrench, seq.on_saturated = tension, wrench, saturated
    return rec


def test_the_offline_analysis_judges_each_hold_as_the_experiment_did():
    """A tension stream that thins and recovers (a busy machine): the holds the sequencer
    rejects online are exactly the holds the offline analysis rejects on the same streams,
    with the same reasons (each counted against the same rate), in runs that thin
    differently."""
    spoiled = 0
    for seed in range(8):
        seq, rig = make(steps=6)
        rng = np.random.default_rng(seed)
        drop_p = rng.uniform(0.0, 0.75, size=40)  # per 0.25 s of the run

        rig.drop_tension = lambda t, rng=rng, p=drop_p: rng.random() < p[int(t / 0.25) % 40]
        rec = record_streams(seq)
        rig.run()
        assert seq.stage == "done", seq.reasons
        report = hold_windows([(0, json.dumps(m)) for m in rig.markers])
        steps = [{"tensions_n": list(s.tensions_n)} for s in seq.plan.steps]
        tension = (np.array(rec["tension"]), np.vstack(rec["values"]))
        chosen, rejected = judge_holds(
            report.holds(), steps, NAMES, tension, np.array(rec["wrench"]),
            np.array(rec["saturated"]), seq.hold_rules,
        )  # fmt: skip
        online = [(h["step"], h["attempt"], h["reasons"]) for h in seq.rejected_holds]
        assert [(h["step"], h["attempt"], h["reasons"]) for h in rejected] == online, seed
        assert sorted(chosen) == sorted(seq.accepted_holds)
        assert {s: g[0].attempt for s, g in chosen.items()} == seq.accepted_holds
        spoiled += len(online)
    assert spoiled > 0  # some runs thinned enough to spoil a hold


def test_a_short_saturation_spoils_a_hold_a_long_one_aborts():
    seq, rig = make(saturation_abort_s=0.1)
    rig.saturated = lambda t: 1.70 <= t < 1.75  # step 1's hold
    rig.run()
    assert seq.stage == "done"
    assert [h["step"] for h in seq.rejected_holds] == [1]
    assert "saturated" in seq.rejected_holds[0]["reasons"][0]

    seq, rig = make(saturation_abort_s=0.1)
    rig.saturated = lambda t: t >= 1.7
    rig.run()
    assert seq.stage == "aborted" and "the JR3 saturated for" in seq.reasons[0]
    assert not any(rig.at_once)  # tolerated for a while: no tick out of turn


def test_the_first_saturated_sample_aborts_by_default():
    seq, rig = make()
    rig.saturated = lambda t: 1.70 <= t < 1.71  # one sample
    rig.run()
    assert seq.stage == "aborted" and "the JR3 saturated" in seq.reasons[0]
    assert ("disable" in [w for _, w in rig.requests]) and not rig.enabled
    assert rig.at_once == [True]  # the engine is asked to tick at once


def test_an_abort_disables_the_controller_it_enabled_at_once_and_only_then():
    """An aborted trial leaves no motor driven: the abort asks the controller it enabled to
    disable, in the same tick; a trial that never asked for an enable asks nothing."""
    seq, rig = make()
    rig.run(events=[(1.5, lambda r, t: r.seq.abort(t, "operator"))])
    disables = [t for t, w in rig.requests if w == "disable"]
    assert disables == [pytest.approx(1.5, abs=DT / 2)], rig.requests
    assert not rig.enabled and seq.stage == "aborted"

    seq, rig = make()
    rig.graph = ["more than one /tension_controller"]  # refused before any enable
    rig.run()
    assert seq.stage == "aborted"
    assert [w for _, w in rig.requests] == [], rig.requests


def test_an_abort_at_once_ends_the_trial_without_a_ramp():
    def gone(r, t):
        r.seq.abort(t, "the rig stopped", at_once=True)

    seq, rig = make()
    end = rig.run(events=[(1.5, gone)])
    assert seq.stage == "aborted" and end == pytest.approx(1.5, abs=2 * DT)


def test_an_operator_abort_and_commands_out_of_order():
    seq, rig = make()
    with pytest.raises(RuntimeError, match="cannot pause"):
        seq.pause(0.0)

    def abort(r, t):
        r.seq.abort(t, "aborted by the operator (~/abort)")

    rig.run(events=[(1.2, abort)])
    assert seq.reasons == ["aborted by the operator (~/abort)"]
    with pytest.raises(RuntimeError, match="cannot start"):
        seq.start(0.0)


def test_rules_refuse_values_out_of_range():
    with pytest.raises(ValueError, match="liveness_periods"):
        SupervisionRules(liveness_periods=float("nan"))
    with pytest.raises(ValueError, match="max_retries"):
        HoldRules(max_retries=-1)
    with pytest.raises(ValueError, match="unknown hold rule"):
        HoldRules.from_dict({"tolerance": 1.0})


def test_a_plan_too_small_to_compare_is_refused(tmp_path):
    from tendon_grasp_ros.experiment.request import TrialSettings
    from tendon_grasp_ros.experiment.trial_session import TrialSession

    # 8 informative pairs of grasp 1 leave the origin outside their set: the trial could
    # only measure 0 against a predicted 0
    with pytest.raises(ValueError, match="8 vertex pairs cannot be compared"):
        TrialSession(TrialSettings(max_steps=8, output_dir=str(tmp_path)))
    session = TrialSession(TrialSettings(max_steps=12, output_dir=str(tmp_path)))
    session.recorder.close()
    assert session.planned_quality > 0


def test_the_jump_bound_covers_the_simulated_rigs_catch_up():
    """The sequencer's copy of how fast a rig's time may run ahead of the wall clock is at
    least the simulated rig's catch-up rate (experiment/ does not import hardware/sim): a
    rig catching up is never taken for a second clock."""
    from tendon_grasp_ros.experiment.sequencer import CLOCK_AHEAD_RATE
    from tendon_grasp_ros.hardware.sim.rig import CATCH_UP_RATE

    assert CLOCK_AHEAD_RATE >= CATCH_UP_RATE


FAILED_SLACK = [
    {"name": "can_bus", "ok": True, "detail": "bus ACTIVE"},
    {"name": "slack", "ok": False, "detail": "f1_t1 1.20 N", "fix": "slacken it"},
]


def test_the_preflight_comes_before_the_enable_and_a_pass_runs_the_trial():
    seq, rig = make(preflight=True)
    rig.run()
    assert seq.stage == "done" and seq.reasons == []
    assert [w for _, w in rig.requests] == ["preflight", "enable", "tare", "release"]
    assert seq.summary()["preflight"] == {
        "passed": True, "override": False, "checks": rig.preflight_checks
    }  # fmt: skip


def test_a_failed_preflight_refuses_the_start_and_enables_nothing():
    seq, rig = make(preflight=True)
    rig.preflight_checks = FAILED_SLACK
    rig.run()
    assert seq.stage == "aborted" and not rig.enabled
    assert [w for _, w in rig.requests] == ["preflight"]
    assert seq.reasons == ["start refused: the pre-flight failed (slack: f1_t1 1.20 N)"]
    assert seq.summary()["preflight"]["passed"] is False
    assert seq.accepted_holds == {}


@pytest.mark.parametrize("checks", [[], None])
def test_no_check_or_no_answer_is_no_pass(checks):
    seq, rig = make(preflight=True)
    rig.preflight_checks = checks
    rig.run(t_end=120.0)
    assert seq.stage == "aborted" and not rig.enabled
    assert "pre-flight" in seq.reasons[0]


def test_an_override_runs_a_failed_preflight_and_records_it():
    seq, rig = make(preflight=True, override=True)
    rig.preflight_checks = FAILED_SLACK
    rig.run()
    assert seq.stage == "done" and "enable" in [w for _, w in rig.requests]
    assert seq.summary()["preflight"] == {
        "passed": False, "override": True, "checks": FAILED_SLACK
    }  # fmt: skip


def test_the_preflight_e_stop_cleared_late_in_the_state_does_not_refuse_the_start():
    """The controller state showing the pre-flight's e-stop a moment after its clear."""
    seq, rig = make(preflight=True)

    rig.preflight_checks = None
    events = [(0.5, lambda r, t: (setattr(r, "fault", "emergency stop requested"), r.state(t),
                                   seq.on_preflight_result(t, FAILED_SLACK[:1]))),
              (0.8, lambda r, t: (setattr(r, "fault", None), r.state(t)))]  # fmt: skip
    rig.run(events=events)
    assert seq.stage == "done", seq.reasons
