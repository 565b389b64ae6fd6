"""Walk cycles (issue 16): which lag is the stride, and the touch sensors' check on it. An evolved
gait drifts, so that a run of several strides may repeat a little better than one; the period is
the first lag that repeats nearly as well as the best, and one or several strides per cycle loop
that same stride. The heights check the period but carry the body's pitch; the touch sensors do
not."""

import importlib.util
import math
import os

import numpy as np
import pytest

from creeper_addon import cycle as cy
from creeper_addon import stride as st

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The hand-made walker and the loop checks of test_cycle (importlib mode puts no test folder on
# sys.path).
_spec = importlib.util.spec_from_file_location(
    "creeper_test_cycle_for_period", os.path.join(ROOT, "tests", "test_cycle.py"))
_cycle_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_cycle_tests)
walker = _cycle_tests.walker
walker_recording, assert_loop = _cycle_tests.walker_recording, _cycle_tests.assert_loop
DT, FPS = _cycle_tests.DT, _cycle_tests.FPS


def distance_with_returns(returns, plateau=0.103, steps=1800):
    """A mean pose distance like an evolved tripod's over 20 s (its figures): the pose leaves
    to 0.12 body lengths within 0.3 s, then stays near `plateau` but for V-shaped returns
    (lag in steps, distance)."""
    lags = np.arange(steps + 1)
    d = np.where(lags < 54, 0.12 * lags / 54, plateau)
    d[54:66] = 0.12
    for lag, depth in returns:
        d = np.minimum(d, depth + (plateau - depth) * np.abs(lags - lag) / 30)
    return d


def test_a_stride_that_repeats_nearly_as_well_as_a_run_of_three_is_the_period():
    """An evolved tripod: its stride of 1.59 s comes back to 0.0825 body lengths, three strides
    (4.84 s) to 0.0737, 12% closer; the run of three made a loop of a dozen steps."""
    min_lag = int(math.ceil(st.MIN_PERIOD_S / DT))
    stride, run = 286, 871
    assert round(st.find_period(distance_with_returns([(stride, 0.0825), (run, 0.0737)]),
                                min_lag)) == stride
    # A stride that repeats clearly worse than the run (29% further) is no period of it.
    assert round(st.find_period(distance_with_returns([(stride, 0.095), (run, 0.0737)]),
                                min_lag)) == run


def pitched(model, rec, amplitude_rad, period_s):
    """The recording with the whole body turned about its centre of mass by amplitude·sin(2πt /
    period_s): a pitch on a clock of its own, which the body-frame pose does not see."""
    t = rec.start_time + np.arange(len(rec.positions)) * rec.dt
    angle = amplitude_rad * np.sin(2 * np.pi * t / period_s)
    com = st.centre_of_mass(model, rec.positions)[:, None, :]
    rel = rec.positions - com
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    turned = np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], -1)
    return rec._replace(positions=turned + com)


def test_the_touch_sensors_confirm_a_stride_whose_heights_repeat_only_with_the_bodys_pitch(
        walker):
    """A walk of 0.9 s whose body pitches by 0.15 rad every 3.1 s and whose feet chatter (each
    sensor drops out on 60% of the steps of a stance): the heights repeat only where the pitch
    and the stride meet again, 7 strides on; the touch sensors repeat every stride."""
    rec = pitched(walker, walker_recording(period=0.9, stride=0.3, seconds=20.0), 0.15, 3.1)
    chatter = np.random.default_rng(5).random(rec.touch.shape) > 0.6
    rec = rec._replace(touch=rec.touch & chatter)
    cycle = cy.make_cycle(walker, rec, fps=FPS)
    assert cycle.period_s == pytest.approx(0.9, abs=DT / 4)
    assert cycle.touch_period_s == pytest.approx(0.9, abs=1 / FPS / 2)
    assert cycle.heights_period_s / cycle.period_s > 5
    assert abs(cycle.period_misses()[1]) <= 0.5
    assert_loop(cycle, walker)


def test_feet_that_never_touch_give_the_touch_sensors_no_period(walker):
    rec = walker_recording(period=0.9, stride=0.3, seconds=8.0)
    cycle = cy.make_cycle(walker, rec._replace(touch=np.zeros_like(rec.touch)), fps=FPS)
    assert cycle.period_s == pytest.approx(0.9, abs=DT / 4) and cycle.touch_period_s is None
    assert cycle.period_misses()[1] is None


def test_a_walk_that_repeats_only_every_ten_strides_keeps_its_loop_of_ten(walker):
    """The chest sways 0.2 m to and fro every 9 s, ten strides of 0.9 s: the whole recording
    repeats exactly after 9 s, which fits in its 20 s only twice; its stretches' 0.89-s
    strides repeat far worse (7% of the body length against 0.15%), so the loop of ten is
    kept, at one stride per cycle and two alike."""
    rec = walker_recording(period=0.9, stride=0.3, seconds=20.0)
    t = rec.start_time + np.arange(len(rec.positions)) * rec.dt
    swaying = rec.positions.copy()
    swaying[:, 1, 0] += 0.2 * np.sin(2 * np.pi * t / 9.0)
    rec = rec._replace(positions=swaying)
    for strides in (1, 2):
        cycle = cy.make_cycle(walker, rec, strides=strides, fps=FPS)
        assert cycle.period_s == pytest.approx(9.0, abs=DT / 4)
        assert (cycle.steady_from, cycle.steady_to) == pytest.approx((2.0, 22.0))
        assert cycle.frame_count == 270 * strides and cycle.closure_error_pct < 0.1
        assert_loop(cycle, walker)


def test_a_walk_that_holds_its_stride_only_for_a_while_loops_that_stretch(walker):
    """A walk of 0.9 s for its first 8 s whose stride then lengthens steadily to 1.3 s: over the
    whole 20 s its stride fits many times, but no lag repeats the pose well; the stretch in
    which it holds 0.9 s repeats exactly, so that stride is looped, and the heights and the
    touch sensors over that stretch confirm it."""
    def strides_at(t):
        later = np.maximum(t - 10.0, 0.0)           # seconds since the stride began to change
        # 1 / period rises from 1/0.9 to 1/1.3 per second over 12 s.
        rate = (1 / 1.3 - 1 / 0.9) / 12.0
        return np.minimum(t, 10.0) / 0.9 + later / 0.9 + rate * later ** 2 / 2
    rec = walker_recording(period=0.9, stride=0.3, seconds=20.0, strides_at=strides_at)
    cycle = cy.make_cycle(walker, rec, fps=FPS)
    assert cycle.period_s == pytest.approx(0.9, abs=DT / 4)
    assert cycle.steady_to <= 11.0 and cycle.closure_error_pct < 0.1
    assert all(abs(miss) <= 0.5 for miss in cycle.period_misses())
    assert cycle.repeat_share < 0.05 and not cycle.warning()
    assert_loop(cycle, walker)
