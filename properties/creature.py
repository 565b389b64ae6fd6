"""Per-object Creeper data (``Object.creeper``): the evolution settings and the state of the last
run, all saved in the .blend. Each creature keeps its own settings and its own run."""

import math

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from ..creeper_addon.physics import MAX_GRAVITY
from ..creeper_addon.settings import MAX_ENERGY_WEIGHT, MAX_FINAL_TRIALS, MAX_HIDDEN, EvolveSettings
from ..creeper_addon.style import StyleParams
from ..creeper_addon.terrain import MAX_BUMP_HEIGHT, MAX_BUMP_LENGTH, MAX_SLOPE

_DEFAULT = EvolveSettings()
_TERRAIN = _DEFAULT.terrain
_PHYSICS = _DEFAULT.physics
_STYLE = _DEFAULT.style


def _inside(limit: float) -> float:
    """A property's bound a whole unit inside a limit the engine itself excludes."""
    return limit - 1.0

STATUS_ITEMS = [
    ('NONE', "Not Evolved", "No evolution has run for this creature"),
    ('RUNNING', "Evolving", "The evolution process is running"),
    ('DONE', "Done", "The evolution ran all its generations"),
    ('STOPPED', "Stopped", "Stopped by the user; Resume continues from the checkpoint"),
    ('INTERRUPTED', "Interrupted", "Blender closed or another file was opened during the run; "
                                   "Resume continues from the checkpoint"),
    ('ERROR', "Failed", "The evolution process failed; see the message"),
    ('LOADED', "Loaded", "The gait and history were loaded from a run evolved elsewhere (a run "
                         "folder or a best.json); Evolve starts a run of this creature's own"),
]


def _style_weight(name: str, field: str, soft_max: float, description: str):
    """A style term's weight (engine: style.StyleParams), 0 = off."""
    return FloatProperty(name=name, default=getattr(_STYLE, field), min=0.0,
                         max=StyleParams.MAX_WEIGHT, soft_max=soft_max, precision=3,
                         description=description)


def _run_state(kind, name: str, description: str = "", **settings):
    """A property of the last run's state: saved, shown read-only, not animatable."""
    return kind(name=name, description=description, options=set(), **settings)


class CREEPER_PG_settings(bpy.types.PropertyGroup):
    model_name: StringProperty(
        name="Model Name", description="Name written to exported model files "
        "(empty: the object's name)")

    population: IntProperty(
        name="Population", default=_DEFAULT.population, min=4, soft_max=200,
        description="Individuals per generation, N (the paper uses 25 to 100)")
    generations: IntProperty(
        name="Generations", default=_DEFAULT.generations, min=1, soft_max=1000,
        description="Generations to evolve; Resume continues up to this number")
    seconds: FloatProperty(
        name="Seconds per Trial", default=_DEFAULT.seconds, min=0.5, soft_max=120.0,
        unit='TIME_ABSOLUTE',
        description="Simulated seconds each individual walks to earn its fitness (paper: 30 s)")
    energy_weight: FloatProperty(
        name="Energy Weight", default=_DEFAULT.energy_weight, min=0.0, max=MAX_ENERGY_WEIGHT,
        soft_max=0.1, precision=4,
        description="w_e of eq. 14: fitness = distance walked - w_e x the summed change of "
                    "the muscle outputs")
    fall_angle: FloatProperty(
        name="Fall Angle", default=_DEFAULT.fall_angle, min=0.0, max=180.0, precision=0,
        description="Degrees the body may turn from its drawn pose before the creature has "
                    "fallen (so has one whose upper half rests on the ground for 1 s); its trial "
                    "then counts the distance up to the fall (0: no fall rule)")
    bump_height: FloatProperty(
        name="Bump Height", default=_TERRAIN.bump_height, min=0.0, max=MAX_BUMP_HEIGHT,
        soft_max=0.5,
        description="Typical height of the random terrain's bumps, in metres")
    bump_length: FloatProperty(
        name="Bump Length", default=_TERRAIN.bump_length, min=0.1, max=MAX_BUMP_LENGTH,
        soft_max=10.0,
        description="Typical distance between the terrain's bumps, in metres")
    roughness: FloatProperty(
        name="Roughness", default=_TERRAIN.roughness, min=0.0, max=1.0, subtype='FACTOR',
        description="Share of small-scale detail in the terrain's height")
    slope: FloatProperty(
        name="Slope", default=_TERRAIN.slope, min=-_inside(MAX_SLOPE), max=_inside(MAX_SLOPE),
        description="Overall incline of the terrain in degrees, uphill positive")
    gravity: FloatProperty(
        name="Gravity", default=_PHYSICS.gravity, min=0.0, max=_inside(MAX_GRAVITY), soft_max=30.0,
        description="Magnitude of gravity in m/s², pulling down the creature's local Z "
                    "(Earth 9.81, Moon 1.62)")
    drag: FloatProperty(
        # The engine takes drag below 1/dt, the step's own rate.
        name="Drag", default=_PHYSICS.drag, min=0.0, max=_inside(1.0 / _PHYSICS.dt), soft_max=10.0,
        description="Air drag in 1/s: each point is slowed by drag x its velocity (0: none)")
    self_collision: BoolProperty(
        name="Self-Collision", default=_PHYSICS.self_collision,
        description="Also collide the creature's points with its own lines (slower); off, the "
                    "body's lines pass through each other as in the paper")
    friction_infinite: BoolProperty(
        name="Infinite Friction", default=_PHYSICS.friction == math.inf,
        description="Infinite: the paper's sticky contacts, where a point on the ground never "
                    "slides and a landing point stops where it lands. Off: the ground's Coulomb "
                    "friction is Friction")
    friction: FloatProperty(
        name="Friction", default=1.0, min=0.0, soft_max=2.0,
        description="Coulomb friction coefficient μ of the ground, when Infinite Friction is "
                    "off: a point on the ground slides once the force along the ground exceeds "
                    "μ times the force pressing it on (rubber on concrete about 1, ice 0.05)")
    backend: EnumProperty(
        name="Backend", default=_DEFAULT.backend,
        items=[('auto', "Auto", "Compiled (numba) where it runs, else numpy"),
               ('numpy', "numpy", "The reference physics in numpy, always there"),
               ('numba', "numba (compiled)", "The same physics compiled with numba, four to six "
                                             "times faster; needs numba installed")],
        description="What simulates the evolution; the backends give the same gaits")
    mutation: FloatProperty(
        name="Mutation", default=_DEFAULT.mu_mut, min=0.0, max=1.0, precision=3, subtype='FACTOR',
        description="mu_mut of eq. 19: chance per weight that one of its 16 bits flips")
    crossover: FloatProperty(
        name="Crossover", default=_DEFAULT.mu_cross, min=0.0, max=1.0, precision=4,
        description="mu_cross of eq. 16: chance per weight that crossover switches parent")
    elites: IntProperty(
        name="Elites", default=_DEFAULT.elites, min=0, soft_max=20,
        description="Best individuals copied unchanged into the next generation (paper: 3)")
    final_trials: IntProperty(
        name="Final Trials", default=_DEFAULT.final_trials, min=0, max=MAX_FINAL_TRIALS,
        soft_max=32,
        description="After the last generation, its ten fittest each walk this many fresh "
                    "terrains, and the best of them there becomes the champion (0: the "
                    "fittest, as the paper; on one terrain the fittest is partly the luckiest)")
    hidden: IntProperty(
        name="Hidden Neurons", default=_DEFAULT.hidden, min=1, max=MAX_HIDDEN,
        soft_max=64, description="Neurons in the network's one hidden layer")
    pairs: BoolProperty(
        name="Pairs of Limbs", default=_DEFAULT.pairs,
        description="Drive the creature's pairs of limbs (Mark Pair) alike, half a stride "
                    "apart, with shared genes: alternating gaits and a smaller search. Off: "
                    "every muscle has genes of its own")
    seed: IntProperty(
        name="Seed", default=_DEFAULT.seed, min=0,
        description="Random seed: the same creature, settings and seed evolve the same gait")
    workers: IntProperty(
        name="Workers", default=0, min=0, soft_max=64,
        description="Processes evaluating the population (0: one per CPU core); the result "
                    "does not depend on it")

    # The style terms (engine: style.py); each weight w divides the distance term by e for every
    # 1/w units of what it penalises, 0 = off (the paper's eq. 14).
    target_speed: FloatProperty(
        name="Target Speed", default=_STYLE.target_speed, min=0.0, max=StyleParams.MAX_SPEED,
        soft_max=3.0, precision=2,
        description="Forward speed to match, in the unit below, instead of walking as far as "
                    "possible: a trial scores v T - |D - v T| for its distance D in T seconds, so "
                    "going too far costs as much as falling short (0: off)")
    speed_unit: EnumProperty(
        name="Speed Unit", default=_STYLE.speed_unit.upper(),
        items=[('METRES', "m/s", "Target speed in metres per second"),
               ('BODIES', "Body Lengths/s", "Target speed in body lengths per second (the "
                                            "drawn creature's larger extent)")],
        description="Unit of the target speed")
    upright_weight: _style_weight(
        "Upright", "upright_weight", 5.0,
        "Penalty for the body's mean turn from its drawn pose: the distance scored is divided "
        "by e for every 1/weight radians (weight 2: a mean tilt of 0.1 rad, 6°, keeps 82%; 0: "
        "off)")
    regularity_weight: _style_weight(
        "Regularity", "regularity_weight", 5.0,
        "Penalty for a stride that does not repeat: the distance scored is divided by e for "
        "every 1/weight body lengths by which the pose one stride later misses (0: off)")
    smoothness_weight: _style_weight(
        "Smoothness", "smoothness_weight", 0.5,
        "Penalty for the bob and lurch of the centre of mass: the distance scored is divided by "
        "e for every 1/weight units of its rms jerk, in sqrt(g³ / body length) (0: off)")

    status: _run_state(EnumProperty, "Status", items=STATUS_ITEMS, default='NONE')
    message: _run_state(StringProperty, "Message", "What the last run reported when it ended")
    ran_on: _run_state(StringProperty, "Backend Used", "What simulated the last run (numpy or "
                       "numba), as its start event said")
    run_dir: _run_state(StringProperty, "Run Folder", "Where the run's checkpoint, history and "
                        "best genome are kept; Resume continues from here", subtype='DIR_PATH')
    loaded_from: _run_state(StringProperty, "Loaded From", "The run folder or genome file the "
                            "gait was loaded from (Load Run)", subtype='FILE_PATH')
    best_genome: _run_state(StringProperty, "Best Genome", "The best genome so far (genome JSON)")
    history: _run_state(StringProperty, "Fitness History",
                        "Every individual's fitness in every generation (JSON)")
    generation: _run_state(IntProperty, "Generation", "Generations completed")
    generations_total: _run_state(IntProperty, "Of", "Generations the run was asked for")
    # Engine values, in metres whatever the scene's unit scale: not LENGTH properties, which
    # Blender shows in scene units.
    best: _run_state(FloatProperty, "Best", "Best fitness in the latest generation (metres). It "
                     "can fall from one generation to the next: every generation, the elites "
                     "too, walks new random terrain, so the last champion may score less on "
                     "this one's; Best Ever keeps the highest")
    best_ever: _run_state(FloatProperty, "Best Ever", "The highest best fitness of any "
                          "generation (metres); its champion is in the run folder's "
                          "best-ever.json, which Load Run can make the creature's gait")
    best_ever_generation: _run_state(IntProperty, "Best Ever Generation",
                                     "The generation of the best ever champion (1 is the first)")
    best_ever_genome: _run_state(StringProperty, "Best Ever Genome",
                                 "The best ever champion (genome JSON)")
    mean: _run_state(FloatProperty, "Mean", "Mean fitness of the last generation (metres)")
    elapsed: _run_state(FloatProperty, "Elapsed", unit='TIME_ABSOLUTE')
    eta: _run_state(FloatProperty, "ETA", "Estimated time until the run's last generation",
                    unit='TIME_ABSOLUTE')
    champion_speed: _run_state(FloatProperty, "Speed",
                               "The latest champion's mean forward speed (m/s)")
    champion_body_speed: _run_state(FloatProperty, "Body Lengths/s",
                                    "The latest champion's mean forward speed in body lengths "
                                    "per second")
    champion_tilt: _run_state(FloatProperty, "Tilt",
                              "The latest champion's mean turn from its drawn pose (degrees)")
    fell_share: _run_state(FloatProperty, "Fell", "Share of the latest generation that fell "
                           "(-1: no fall rule)")
    unphysical_share: _run_state(FloatProperty, "Broke Physics",
                                 "Share of the latest generation whose lines stretched past "
                                 "twice their length or that moved faster than 10 m/s")
    backwards_share: _run_state(FloatProperty, "Backwards",
                                "Share of the latest generation that went backwards")
    diagnosis: _run_state(StringProperty, "Why Nothing Scored",
                          "When no one of the latest generation scored above 0: why, and what "
                          "usually helps")
    graph: _run_state(PointerProperty, "Fitness Graph",
                      "The run's fitness graph (the paper's Figure 7)", type=bpy.types.Image)


CLASSES = (CREEPER_PG_settings,)


def register_properties():
    bpy.types.Object.creeper = PointerProperty(type=CREEPER_PG_settings)


def unregister_properties():
    del bpy.types.Object.creeper
