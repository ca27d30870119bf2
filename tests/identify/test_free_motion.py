"""What is fitted, chosen from the data: a record that starts hanging still, is lifted by
hand, released, pushed mid-swing and caught at the end; and one that starts held at the
release angle. The motion is written here in closed form (a damped swing quantised like a
4000-count encoder), so the hand's intervals are known exactly."""

from __future__ import annotations

import math

import numpy as np

from rig.identify.measured import Run, Signal
from rig.identify.windows import assign_holdout, make_windows, plan_windows

RATE, LSB = 500.0, 2 * math.pi / 4000
OMEGA, DECAY = 2 * math.pi * 1.1, 0.15


def _swing(t: np.ndarray, start: float, amplitude: float) -> np.ndarray:
    s = t - start
    return amplitude * np.exp(-DECAY * s) * np.cos(OMEGA * s)


def _run(time: np.ndarray, angle: np.ndarray) -> Run:
    rng = np.random.default_rng(4)
    quantised = np.round((angle + 0.3 * LSB * rng.standard_normal(len(angle))) / LSB) * LSB
    signal = Signal("angle", time, quantised, 0.45 * LSB, LSB)
    return Run("hand", {"angle": signal}, np.array([0.0]), np.array([0]))


def test_a_hand_lift_a_push_and_a_catch_are_left_out() -> None:
    time = np.arange(0, 24, 1 / RATE)
    lift_start, release, push, push_end, catch = 1.0, 2.0, 9.0, 9.0 + 1 / 2.2, 20.0
    angle = np.zeros_like(time)
    lift = (time >= lift_start) & (time < release)
    angle[lift] = 1.0 * (1 - np.cos(math.pi * (time[lift] - lift_start))) / 2
    free = (time >= release) & (time < push)
    angle[free] = _swing(time[free], release, 1.0)
    # A push for half a swing: the swing is larger after it.
    pushed = time >= push
    level = _swing(np.array([push]), release, 1.0)[0]
    after = _swing(time[pushed], push, 1.0) * 0.8 / abs(np.cos(0.0))
    angle[pushed] = after + (level - after[0]) * np.exp(-(time[pushed] - push) * 20)
    angle[time >= catch] = angle[np.searchsorted(time, catch)]  # caught and held
    plan = plan_windows([_run(time, angle)], 1.0, False, True, 9)
    reasons = {s.reason: s for s in plan.left_out}
    lifted = reasons["held at rest, then moved by hand up to the release"]
    assert lifted.t0 == 0.0 and abs(lifted.t1 - release) < 0.02
    grown = reasons["the swing grew (energy added from outside: a push, a hand)"]
    assert grown.t0 <= push and grown.t1 >= push_end
    assert grown.t1 - grown.t0 < 2.5  # no more than about two half swings around it
    stop = reasons["after the final stop"]
    assert catch - 1.2 < stop.t0 < catch  # a period before the catch
    fitted = [(s.t0, s.t1) for s in plan.stretches]
    assert fitted[0][0] == lifted.t1 and fitted[-1][1] == stop.t0
    assert all(not (s.t0 < push < s.t1) for s in plan.stretches)


def test_a_start_held_at_the_release_angle_is_fitted_from_the_release() -> None:
    time = np.arange(0, 8, 1 / RATE)
    release = 0.7
    angle = np.where(time < release, 1.2, _swing(time, release, 1.2))
    plan = plan_windows([_run(time, angle)], 1.0, False, True, 9)
    (held,) = [s for s in plan.left_out if s.reason.startswith("held")]
    assert held.reason == "held still before the release"
    # The release is found to within the time the swing takes to leave the stillness band.
    assert release - 0.01 <= held.t1 <= release + 0.05
    assert plan.stretches[0].t0 == held.t1


def test_many_short_runs_hold_windows_out_across_them() -> None:
    runs = []
    for k in range(8):
        time = np.arange(0, 1.6, 1 / RATE)
        runs.append(_run(time, _swing(time, 0.0, 0.5 + 0.05 * k)))
    plan = plan_windows(runs, 1.0, False, True, 9)
    windows = make_windows(runs, plan.length, False, plan)
    description = assign_holdout(windows, len(runs), "auto", 3)
    assert "across the sessions" in description
    assert not plan.left_out  # each run starts at a turning point: none was held
    held = [w for w in windows if w.heldout]
    assert len(held) >= 2 and len({w.run for w in held}) >= 2
    assert len(windows) - len(held) >= 2 * len(held)
