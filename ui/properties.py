"""Per-object Creeper data (``Object.creeper``): the evolution settings and the state of the last
run, all saved in the .blend. Each creature keeps its own settings and its own run."""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from ..creeper_addon.settings import MAX_ENERGY_WEIGHT, EvolveSettings
from ..creeper_addon.terrain import MAX_BUMP_HEIGHT, MAX_BUMP_LENGTH
from ..operators.evolve import PRESETS, SETTINGS_FLAGS

_DEFAULT = EvolveSettings()
_TERRAIN = _DEFAULT.terrain
_PHYSICS = _DEFAULT.physics

STATUS_ITEMS = [
    ('NONE', "Not Evolved", "No evolution has run for this creature"),
    ('RUNNING', "Evolving", "The evolution process is running"),
    ('DONE', "Done", "The evolution ran all its generations"),
    ('STOPPED', "Stopped", "Stopped by the user; Resume continues from the checkpoint"),
    ('INTERRUPTED', "Interrupted", "Blender closed or another file was opened during the run; "
                                   "Resume continues from the checkpoint"),
    ('ERROR', "Failed", "The evolution process failed; see the message"),
]

_RUN = set()  # run state: saved, shown read-only, not animatable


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
        name="Seconds per Trial", default=_DEFAULT.seconds, min=0.5, soft_max=120.0, unit='TIME_ABSOLUTE',
        description="Simulated seconds each individual walks to earn its fitness (paper: 30 s)")
    energy_weight: FloatProperty(
        name="Energy Weight", default=_DEFAULT.energy_weight, min=0.0, max=MAX_ENERGY_WEIGHT,
        soft_max=0.1, precision=4,
        description="w_e of eq. 14: fitness = distance walked - w_e x the summed change of "
                    "the muscle outputs")
    fall_angle: FloatProperty(
        name="Fall Angle", default=_DEFAULT.fall_angle, min=0.0, max=180.0, precision=0,
        description="Degrees the body may turn from its drawn pose before the creature has "
                    "fallen (so has one whose upper half touches the ground); its trial then "
                    "counts the distance up to the fall (0: no fall rule)")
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
        name="Slope", default=_TERRAIN.slope, min=-44.0, max=44.0,
        description="Overall incline of the terrain in degrees, uphill positive")
    gravity: FloatProperty(
        name="Gravity", default=_PHYSICS.gravity, min=0.0, max=999.0, soft_max=30.0,
        description="Magnitude of gravity in m/s², pulling down the creature's local Z "
                    "(Earth 9.81, Moon 1.62)")
    drag: FloatProperty(
        name="Drag", default=_PHYSICS.drag, min=0.0, max=179.0, soft_max=10.0,
        description="Air drag in 1/s: each point is slowed by drag x its velocity (0: none)")
    self_collision: BoolProperty(
        name="Self-Collision", default=_PHYSICS.self_collision,
        description="Also collide the creature's points with its own lines (slower); off, the "
                    "body's lines pass through each other as in the paper")
    mutation: FloatProperty(
        name="Mutation", default=_DEFAULT.mu_mut, min=0.0, max=1.0, precision=3, subtype='FACTOR',
        description="mu_mut of eq. 19: chance per weight that one of its 16 bits flips")
    crossover: FloatProperty(
        name="Crossover", default=_DEFAULT.mu_cross, min=0.0, max=1.0, precision=4,
        description="mu_cross of eq. 16: chance per weight that crossover switches parent")
    elites: IntProperty(
        name="Elites", default=_DEFAULT.elites, min=0, soft_max=20,
        description="Best individuals copied unchanged into the next generation (paper: 3)")
    hidden: IntProperty(
        name="Hidden Neurons", default=_DEFAULT.hidden, min=1, max=4096,
        soft_max=64, description="Neurons in the network's one hidden layer")
    seed: IntProperty(
        name="Seed", default=_DEFAULT.seed, min=0,
        description="Random seed: the same creature, settings and seed evolve the same gait")
    workers: IntProperty(
        name="Workers", default=0, min=0, soft_max=64,
        description="Processes evaluating the population (0: one per CPU core); the result "
                    "does not depend on it")

    status: EnumProperty(name="Status", items=STATUS_ITEMS, default='NONE', options=_RUN)
    message: StringProperty(name="Message", options=_RUN,
                            description="What the last run reported when it ended")
    run_dir: StringProperty(name="Run Folder", subtype='DIR_PATH', options=_RUN,
                            description="Where the run's checkpoint, history and best genome "
                                        "are kept; Resume continues from here")
    best_genome: StringProperty(name="Best Genome", options=_RUN,
                                description="The best genome so far (genome JSON)")
    history: StringProperty(name="Fitness History", options=_RUN,
                            description="Every individual's fitness in every generation (JSON)")
    generation: IntProperty(name="Generation", options=_RUN,
                            description="Generations completed")
    generations_total: IntProperty(name="Of", options=_RUN,
                                   description="Generations the run was asked for")
    # Engine values, in metres whatever the scene's unit scale: not LENGTH properties, which
    # Blender shows in scene units.
    best: FloatProperty(name="Best", options=_RUN,
                        description="Best fitness in the latest generation (metres)")
    mean: FloatProperty(name="Mean", options=_RUN,
                        description="Mean fitness of the last generation (metres)")
    elapsed: FloatProperty(name="Elapsed", options=_RUN, unit='TIME_ABSOLUTE')
    eta: FloatProperty(name="ETA", options=_RUN, unit='TIME_ABSOLUTE',
                       description="Estimated time until the run's last generation")
    graph: PointerProperty(name="Fitness Graph", type=bpy.types.Image, options=_RUN,
                           description="The run's fitness graph (the paper's Figure 7)")


CLASSES = (CREEPER_PG_settings,)


def register_properties():
    bpy.types.Object.creeper = PointerProperty(type=CREEPER_PG_settings)


def unregister_properties():
    del bpy.types.Object.creeper
