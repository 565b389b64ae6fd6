"""Walk cycles (issue 16): the period, the loop's start, the root motion and the closing, checked
against gaits whose period is known (a hand-made walker, a creature driven by a sine controller)
and against independent estimates on evolved champions; and the gaits that are refused."""

import glob
import math
import os

import numpy as np
import pytest

from creeper_addon import cycle as cy
from creeper_addon import stride as st
from creeper_addon.controller import genome_length_for
from creeper_addon.evolve import Evolution, evolve
from creeper_addon.genome import make_genome
from creeper_addon.model import parse_model, read_model
from creeper_addon.replay import random_network
from creeper_addon.settings import MUSCLE_MAX_DELTA, EvolveSettings
from creeper_addon.simulate import ControlParams

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FPS = 30.0
DT = 1.0 / 180.0

# A hand-animated biped for recordings made without physics: hip and chest move on at constant
# speed with a bob, the two feet take turns standing still (touching) and swinging forward.
WALKER = """name walker
point 0.0 0.5 2.0
point 0.2 0.45 1.0
point -0.1 0.0 0.5
point 0.1 0.0 0.5
line 0 1
line 0 2
line 0 3
line 1 2
muscle 1 3
"""


@pytest.fixture(scope="module")
def walker():
    return parse_model(WALKER, "walker.txt")[0]


def _swing(u):
    """0 -> 1 with zero speed at both ends."""
    return u - np.sin(2 * np.pi * u) / (2 * np.pi)


def walker_recording(period, stride, seconds, drift=0.0, start=2.0, strides_at=None):
    """The walker's gait at every physics step from `start`, with the chest rising `drift` metres
    per period (a gait that does not quite repeat). `strides_at(t)`, if given, is how many
    strides it has taken by time t (t / period by default): a gait whose stride changes."""
    t = start + np.arange(int(round(seconds / DT)) + 1) * DT
    taken = t / period if strides_at is None else strides_at(t)
    positions = np.zeros((len(t), 4, 2))
    touch = np.zeros((len(t), 4), dtype=bool)
    positions[:, 0, 0] = stride * taken
    positions[:, 0, 1] = 0.5 + 0.02 * np.sin(4 * np.pi * taken)
    positions[:, 1] = positions[:, 0] + [0.2, -0.05]
    positions[:, 1, 1] += drift * taken
    for foot, (offset, shift) in enumerate(((-0.1, 0.0), (0.1, 0.5))):
        phase = taken + shift
        steps, within = np.floor(phase), phase % 1.0
        swinging = within >= 0.5
        u = np.where(swinging, (within - 0.5) / 0.5, 0.0)
        positions[:, 2 + foot, 0] = offset + stride * (steps - shift + _swing(u))
        positions[:, 2 + foot, 1] = 0.05 * np.sin(np.pi * u)
        touch[:, 2 + foot] = ~swinging
    return st.Recording(DT, start, positions, touch, None)


def assert_loop(cycle, model):
    """What every cycle must give an animator: a seamless loop, and planted feet that stay put
    once the root's motion is added back (checked here, not read from the cycle's own slide)."""
    scale = model.body_length
    assert np.abs(cycle.frames[-1] - cycle.frames[0]).max() <= 1e-6 * scale
    world = cycle.with_root()
    assert not (cycle.planted & ~cycle.touch).any()
    for k in range(model.n_points):
        for f in range(cycle.frame_count):
            if cycle.planted[f, k] and cycle.planted[f + 1, k]:
                assert np.hypot(*(world[f + 1, k] - world[f, k])) < 1e-3, (k, f)
    # The loop repeats with the root's offset: point k at loop 2, frame 0 is where loop 1 ended.
    offset = world[0] + [cycle.strides * cycle.stride_m, 0.0]
    assert np.abs(offset - world[-1]).max() <= 1e-6 * scale
    assert cycle.frame_count == round(cycle.strides * cycle.period_s * cycle.fps)
    assert np.allclose(cycle.root[:, 1], 0.0)


def test_a_hand_made_walk_gives_its_period_stride_and_speed(walker):
    rec = walker_recording(period=0.9, stride=0.3, seconds=8.0)
    cycle = cy.make_cycle(walker, rec, fps=FPS)
    assert cycle.period_s == pytest.approx(0.9, abs=DT / 4)
    assert cycle.stride_m == pytest.approx(0.3, abs=1e-3)
    assert cycle.speed_m_s == pytest.approx(0.3 / 0.9, rel=1e-2)
    assert cycle.closure_error_pct < 0.1
    assert cycle.frame_count == 27
    assert cycle.planted[:, 2:].any(axis=0).all() and not cycle.planted[:, :2].any()
    assert_loop(cycle, walker)


def test_a_period_between_two_physics_steps_is_found_to_a_fraction_of_a_step(walker):
    period = 0.8 + DT / 2
    rec = walker_recording(period=period, stride=0.25, seconds=8.0)
    assert cy.make_cycle(walker, rec, fps=FPS).period_s == pytest.approx(period, abs=DT / 4)


def test_two_strides_per_cycle_carry_the_root_two_strides(walker):
    rec = walker_recording(period=0.9, stride=0.3, seconds=8.0)
    cycle = cy.make_cycle(walker, rec, strides=2, fps=FPS)
    assert cycle.strides == 2 and cycle.frame_count == 54
    assert cycle.root[-1, 0] == pytest.approx(0.6, abs=2e-3)
    assert cycle.period_s == pytest.approx(0.9, abs=DT / 4)
    assert_loop(cycle, walker)


def test_the_closure_error_is_the_seam_jump_before_closing_and_the_ramp_spares_planted_feet(
        walker):
    drift = 0.01        # the chest rises 1 cm per stride: 2% of the 0.5 m body
    rec = walker_recording(period=0.9, stride=0.3, seconds=8.0, drift=drift)
    cycle = cy.make_cycle(walker, rec, fps=FPS)
    assert cycle.closure_error_pct == pytest.approx(100 * drift / walker.body_length, rel=0.05)
    assert cycle.period_s == pytest.approx(0.9, abs=DT / 4)
    assert_loop(cycle, walker)
    # The feet repeat exactly, so the ramp leaves them as recorded, in the air and planted, but
    # for what the drift's bias on the period (a tenth of a step, 0.5 ms) leaves them to close:
    # under a millimetre.
    times = cycle.start_time + np.arange(cycle.frame_count + 1) * cycle.period_s / 27
    recorded = rec.start_time + np.arange(len(rec.positions)) * DT
    world = cycle.with_root()
    for foot in (2, 3):
        for axis in (0, 1):
            expected = np.interp(times, recorded, rec.positions[:, foot, axis])
            assert np.allclose(world[:, foot, axis] - world[0, foot, axis],
                               expected - expected[0], atol=1e-3)


def test_cycle_json_holds_frames_in_place_root_and_figures(walker):
    cycle = cy.make_cycle(walker, walker_recording(0.9, 0.3, 8.0), fps=FPS)
    d = cycle.to_dict()
    assert d["format"] == "creeper-cycle" and d["version"] == 1
    assert len(d["frames"]) == len(d["root"]) == len(d["touch"]) == d["frame_count"] + 1
    assert len(d["frames"][0]) == 2 * walker.n_points
    assert np.allclose(np.array(d["frames"]).reshape(-1, 4, 2), cycle.frames)
    for key in ("period_s", "period_frames", "stride_m", "speed_m_s", "closure_error_pct",
                "heights_period_s", "touch_period_s"):
        assert d[key] == getattr(cycle, key)
    # A gait that repeats all through: its stride repeats over the whole recording.
    assert (d["steady_from"], d["steady_to"]) == pytest.approx((2.0, 10.0))


def test_a_gait_that_falls_late_loops_on_the_strides_before_the_fall(walker):
    rec = walker_recording(period=0.9, stride=0.3, seconds=8.0)._replace(fell_at=8.5)
    cycle = cy.make_cycle(walker, rec, fps=FPS)
    assert cycle.period_s == pytest.approx(0.9, abs=DT / 4)
    assert cycle.start_time + cycle.period_s <= 8.5 - cy.FALL_MARGIN_S + DT
    assert_loop(cycle, walker)
    # Too little walk before the fall for two strides: refused, and the fall is why.
    with pytest.raises(cy.CycleError, match=r"walker falls over on flat ground after 4.5 s, and "
                                            r"in the 1.5 s before: .*shorter than two") as e:
        cy.make_cycle(walker, rec._replace(fell_at=4.5))
    assert "\n" not in str(e.value)


def test_a_recording_shorter_than_two_periods_is_refused(walker):
    with pytest.raises(cy.CycleError, match="shorter than two") as e:
        cy.make_cycle(walker, walker_recording(period=0.9, stride=0.3, seconds=1.5))
    assert "\n" not in str(e.value)


def test_a_loop_of_many_strides_needs_only_fit_once_and_loops_the_stride_of_one(walker):
    """The stride's repeats are the period's to show (it fits twice); a loop of 5 strides of
    0.9 s fits once in 8 s and loops the stride that one stride per cycle loops."""
    rec = walker_recording(period=0.9, stride=0.3, seconds=8.0)
    one, five = cy.make_cycle(walker, rec, fps=FPS), cy.make_cycle(walker, rec, strides=5, fps=FPS)
    assert five.period_s == pytest.approx(one.period_s, abs=DT / 4)
    assert five.frame_count == 135 and five.root[-1, 0] == pytest.approx(1.5, abs=5e-3)
    assert_loop(five, walker)


def test_more_strides_than_the_recording_holds_are_refused_with_the_period_found(walker):
    with pytest.raises(cy.CycleError, match=r"shorter than a cycle of 9 x 0.90 s and 0.1 s "
                                            r"either side \(best match 0.90 s apart") as e:
        cy.make_cycle(walker, walker_recording(period=0.9, stride=0.3, seconds=8.0), strides=9)
    assert "\n" not in str(e.value)


def test_a_gait_that_never_repeats_is_refused_with_its_best_match(walker):
    rec = walker_recording(period=0.9, stride=0.3, seconds=8.0)
    rng = np.random.default_rng(3)
    wander = np.cumsum(rng.normal(0, 0.004, rec.positions.shape), axis=0)
    noisy = rec._replace(positions=rec.positions + wander)
    with pytest.raises(cy.CycleError, match=r"no (repeating )?stride.*best match") as e:
        cy.make_cycle(walker, noisy)
    assert "\n" not in str(e.value)


def test_a_gait_that_finds_its_stride_late_loops_on_its_steady_stretch_and_says_where(walker):
    """Evolved gaits change as they go: over the whole recording the pose does not come back,
    over a steady stretch it does. The loop is cut from the stretch that repeats best, at its own
    period; the wandering strides before it alone are still refused."""
    rec = walker_recording(period=0.9, stride=0.3, seconds=20.0)
    settled = int(round(13.0 / DT))                   # wanders for 13 s, then walks for 7
    wander = np.cumsum(np.random.default_rng(3).normal(0, 0.006, rec.positions.shape), axis=0)
    wander[:settled] -= wander[settled]
    wander[settled:] = 0.0
    late = rec._replace(positions=rec.positions + wander)
    cycle = cy.make_cycle(walker, late, fps=FPS)
    assert cycle.period_s == pytest.approx(0.9, abs=DT / 4)
    assert cycle.start_time >= 15.0 and cycle.closure_error_pct < 0.5
    assert cy.STEADY_S <= cycle.steady_to - cycle.steady_from < rec.seconds
    assert f"repeating over t = {cycle.steady_from:.1f}-22.0 s" in cycle.summary()
    assert_loop(cycle, walker)
    assert_period_agrees_with_the_heights(cycle, late)
    wandering = late._replace(positions=late.positions[:settled], touch=late.touch[:settled])
    with pytest.raises(cy.CycleError, match=r"no (repeating )?stride.*best match.*nor in any "
                                            r"stretch of 5 s or more") as e:
        cy.make_cycle(walker, wandering)
    assert "\n" not in str(e.value)


# --- independent estimate: the autocorrelation of every point's height -----------------------

def height_period(rec):
    """Seconds: stride.height_period, the check on find_period (None if the heights never
    correlate again)."""
    lag = st.height_period(rec, int(math.ceil(st.MIN_PERIOD_S / rec.dt)))
    return None if lag is None else lag * rec.dt


def assert_period_agrees_with_the_heights(cycle, rec):
    """The cycle's period against the heights' within one frame. The heights may repeat only at a
    multiple of the pose's period (or the pose at a multiple of theirs: points that bob twice a
    stride), so the two are compared at the multiple nearest their ratio, in frames. Both over
    the stretch of `rec` the cycle's stride was found to repeat over."""
    first = int(round((cycle.steady_from - rec.start_time) / rec.dt))
    last = int(round((cycle.steady_to - rec.start_time) / rec.dt))
    heights = height_period(rec._replace(positions=rec.positions[first:last + 1],
                                         start_time=cycle.steady_from))
    assert heights is not None, "the heights never correlate again"
    assert cycle.heights_period_s == pytest.approx(heights, abs=1e-9)     # what it reports
    ratio = heights / cycle.period_s
    if ratio >= 1:
        miss = heights - round(ratio) * cycle.period_s
    else:
        miss = cycle.period_s - round(1 / ratio) * heights
    assert abs(miss) * cycle.fps <= 1.0, (cycle.period_s, heights)


def test_the_hand_made_walks_period_agrees_with_its_heights(walker):
    rec = walker_recording(period=0.85, stride=0.3, seconds=8.0)
    assert height_period(rec) == pytest.approx(0.85, abs=DT / 4)
    assert_period_agrees_with_the_heights(cy.make_cycle(walker, rec, fps=FPS), rec)


def test_a_pose_drifting_slowly_under_a_ripple_has_no_stride(walker):
    """A pose close to itself at short lags only, as an evolved biped's that sags: the ripple's
    dips on the rising pose distance are no returns of the pose (the first deep dip, taken for a
    stride, made a loop of a gait that never repeats)."""
    t = 2.0 + np.arange(int(round(8.0 / DT)) + 1) * DT
    positions = np.repeat(walker.points[None], len(t), axis=0)
    positions[..., 0] += 0.3 * (t - t[0])[:, None]               # glides on at 0.3 m/s
    positions[:, 1, 1] += 0.1 * (t - t[0]) / 8.0                  # the chest rises, for good
    positions[:, 2, 1] += 0.002 * (1 - np.cos(2 * np.pi * t / 0.25))
    rec = st.Recording(DT, 2.0, positions, np.zeros(positions.shape[:2], bool), None)
    with pytest.raises(cy.CycleError, match="no stride repeats") as e:
        cy.make_cycle(walker, rec)
    assert "\n" not in str(e.value) and "comes back only to" in str(e.value)
    assert height_period(rec) is None


class SineDrive:
    """A hand-made controller: muscle m changes its length by amplitude·sin(2πt/period + phase m)
    per control step, so the drive repeats exactly every `period` seconds."""

    def __init__(self, period, phases, amplitude):
        self.period, self.phases, self.amplitude = period, np.asarray(phases), amplitude

    def forward(self, inputs, time_s):
        return self.amplitude * np.sin(2 * np.pi * time_s / self.period + self.phases)[None, :]


def quadruped():
    return read_model(os.path.join(ROOT, "models", "quadruped.txt"))[0]


def sine_quadruped_recording(period=0.8, amplitude=0.2, seconds=20.0):
    # Left legs against right, each knee a quarter period behind its hip (muscle order of the file).
    phases = np.pi * np.array([0, 0.5, 1, 1.5, 1, 1.5, 0, 0.5])
    return cy.record(quadruped(), SineDrive(period, phases, amplitude),
                     control=ControlParams(max_delta=MUSCLE_MAX_DELTA), warmup_s=2.0,
                     seconds=seconds)


DRIVES = [(0.6, 0.2), (0.8, 0.15), (0.8, 0.2)]
"""(period s, amplitude) of sine drives the quadruped walks with. Its sticky feet make the
response sensitive: a drive may settle into a stride of twice its period or into none."""


def test_a_quadruped_driven_by_a_sine_loops_at_a_multiple_of_the_drives_period():
    model, looped = quadruped(), 0
    for period, amplitude in DRIVES:
        rec = sine_quadruped_recording(period, amplitude)
        try:
            cycle = cy.make_cycle(model, rec, fps=FPS)
        except cy.CycleError as e:
            assert "\n" not in str(e)
            continue
        looped += 1
        multiple = max(1, round(cycle.period_s / period))
        assert cycle.period_s == pytest.approx(multiple * period, abs=1 / FPS)
        assert_period_agrees_with_the_heights(cycle, rec)
        assert cycle.closure_error_pct <= cy.MAX_CLOSURE_PCT
        assert cycle.planted.any()
        assert_loop(cycle, model)
    assert looped >= 2


def test_a_real_recording_shorter_than_two_periods_is_refused():
    with pytest.raises(cy.CycleError, match="shorter than two|no stride repeats") as e:
        cy.make_cycle(quadruped(), sine_quadruped_recording(seconds=1.2))
    assert "\n" not in str(e.value) and "best match" in str(e.value)


# --- refusals on real physics --------------------------------------------------------------------

POLE = """name pole
point 0 0 1
point 0.3 1.0 1
point 0.35 1.0 1
line 0 1
line 1 2
muscle 0 2
"""


def test_a_creature_that_falls_over_is_refused():
    pole = parse_model(POLE, "pole.txt")[0]
    with pytest.raises(cy.CycleError, match="pole falls over") as e:
        cy.make_cycle(pole, cy.record(pole, None, warmup_s=1.0, seconds=4.0))
    assert "\n" not in str(e.value)


def test_a_random_network_that_only_twitches_is_refused():
    model = quadruped()
    network = random_network(model, seed=7)
    rec = cy.record(model, network, control=ControlParams(max_delta=MUSCLE_MAX_DELTA),
                    warmup_s=2.0, seconds=6.0)
    with pytest.raises(cy.CycleError, match="twitches in place") as e:
        cy.make_cycle(model, rec)
    assert "\n" not in str(e.value)


# --- evolved champions: the bundled creatures and some nobody tuned for -------------------------

def test_a_genome_is_recorded_for_the_rest_of_its_trial_after_a_short_warm_up():
    """The recording fills the trial the gait was evolved in (29 s after the 1-s warm-up of the
    default 30-s trials; it held 20 s after 3 s before): the longer it is, the more stretches a
    steady stride is found in. Not beyond the trial: evolution never saw what the gait does
    later."""
    model = read_model(os.path.join(ROOT, "models", "quadruped.txt"))[0]
    genes = np.zeros(genome_length_for(model, 4), dtype=np.uint16)

    def genome(**settings):
        return make_genome(model, genes, 4, settings=settings)
    assert cy.DEFAULT_WARMUP_S == 1.0
    assert cy.recording_seconds(genome(seconds=30.0)) == 29.0
    assert cy.recording_seconds(genome(seconds=30.0), warmup_s=6.0) == 24.0
    assert cy.recording_seconds(genome(seconds=12.0)) == 11.0
    assert cy.recording_seconds(genome()) == cy.DEFAULT_SECONDS == 29.0
    with pytest.raises(cy.CycleError, match="trials of 3 s, no longer than the warm-up of 3 s"):
        cy.recording_seconds(genome(seconds=3.0), warmup_s=3.0)


CREATURES = sorted(glob.glob(os.path.join(ROOT, "models", "*.txt"))
                   + glob.glob(os.path.join(ROOT, "tests", "cycle_creatures", "*.txt")))


def short_champion(model):
    """A short evolution's champion: a few seconds of CPU, trials of 6 s."""
    settings = EvolveSettings(population=8, generations=4, seconds=6.0, seed=1, workers=1)
    return evolve(Evolution.start(model, settings), workers=1).best_genome()


@pytest.mark.parametrize("path", CREATURES, ids=lambda p: os.path.basename(p)[:-4])
def test_a_short_champion_loops_or_is_refused_in_one_line_and_its_best_loop_is_seamless(path):
    """Short champions seldom walk steadily: each gives a loop that keeps every promise (its
    period that of a foot's height within a frame) or a one-line refusal; either way, unless it
    fell, the loop cut at its best start is seamless and spares the feet it plants (all but a
    foot that never lifts, which the engine refuses)."""
    model = read_model(path)[0]
    genome = short_champion(model)
    # walk_cycle records the 5 s after a 1 s warm-up: evolution saw 6 s of this gait.
    rec = cy.record(model, genome.controller(1), genome.physics, genome.control, 1.0, 5.0,
                    genome.fall_angle)
    try:
        cycle = cy.walk_cycle(model, genome, warmup_s=1.0, fps=FPS)
    except cy.CycleError as e:
        assert "\n" not in str(e) and model.name in str(e)
        if rec.fell_at is not None:
            assert "falls over" in str(e)
            return
        distance = st.lag_distance(st.pose_rows(model, rec), (len(rec.positions) - 1) // 2)
        lag = st.find_period(distance, int(math.ceil(st.MIN_PERIOD_S / DT)))
        if lag is None or 2 * lag + 40 > len(rec.positions):
            return
        start = int(np.argmin(st.best_start(model, rec, lag, 18, 0.0).cost))
        cycle = cy.cut_cycle(model, rec, start, lag, FPS)
        cycle.planted[:, cycle.planted.all(axis=0)] = False
    else:
        assert np.array_equal(cycle.frames, cy.make_cycle(model, rec, fps=FPS).frames)
        assert_period_agrees_with_the_heights(cycle, rec)
        assert cycle.closure_error_pct <= cy.MAX_CLOSURE_PCT
    assert_loop(cycle, model)
