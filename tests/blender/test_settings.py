"""The evolution settings on each object: the paper's defaults, a tooltip each, presets."""

import bpy
import pytest

SETTINGS = ("population", "generations", "seconds", "energy_weight", "fall_angle", "bump_height",
            "bump_length", "roughness", "slope", "mutation", "crossover", "elites", "final_trials",
            "hidden",
            "seed", "workers")


def test_defaults_are_the_engines_and_the_paper_preset_the_papers(walker, ext):
    s = walker().creeper
    engine = ext("creeper_addon.evolve").EvolveSettings()
    assert (s.population, s.seconds, s.elites) == (50, 30.0, 3)
    assert s.mutation == pytest.approx(0.35) and s.crossover == pytest.approx(0.001)
    assert (s.generations, s.final_trials) == (300, 8)
    for name, field in (("population", "population"), ("generations", "generations"),
                        ("seconds", "seconds"), ("hidden", "hidden"), ("seed", "seed"),
                        ("energy_weight", "energy_weight"), ("fall_angle", "fall_angle"),
                        ("mutation", "mu_mut"), ("final_trials", "final_trials"),
                        ("crossover", "mu_cross"), ("elites", "elites")):
        assert getattr(s, name) == pytest.approx(getattr(engine, field)), name
    for name in ("bump_height", "bump_length", "roughness", "slope"):
        assert getattr(s, name) == pytest.approx(getattr(engine.terrain, name)), name
    assert s.workers == 0 and "--workers" not in ext("properties.presets").settings_flags(s)


def test_every_setting_has_a_tooltip():
    properties = bpy.types.Object.bl_rna.properties["creeper"].fixed_type.properties
    for name in SETTINGS:
        assert len(properties[name].description) > 20, name


def test_presets_set_the_settings_and_keep_seed_and_workers(walker):
    obj = walker()
    s = obj.creeper
    s.seed, s.workers, s.mutation = 7, 2, 0.5
    bpy.ops.creeper.settings_preset(preset='QUICK')
    assert (s.population, s.generations, s.seconds) == (20, 20, 10.0)
    assert s.mutation == pytest.approx(0.35)
    assert (s.seed, s.workers) == (7, 2)
    bpy.ops.creeper.settings_preset(preset='PAPER')
    assert (s.population, s.generations, s.seconds) == (50, 100, 30.0)
    assert s.mutation == pytest.approx(0.1) and s.final_trials == 0


def test_each_object_has_its_own_settings(walker):
    first, second = walker("first"), walker("second")
    first.creeper.population = 12
    assert second.creeper.population == 50


def test_settings_become_the_engines_flags(walker, ext):
    flags_of = ext("properties.presets").settings_flags
    s = walker().creeper
    s.population, s.slope, s.workers = 12, 3.5, 2
    flags = flags_of(s)
    assert flags[flags.index("--population") + 1] == "12"
    assert flags[flags.index("--slope") + 1] == "3.5"
    assert flags[flags.index("--workers") + 1] == "2"
    assert flags[flags.index("--backend") + 1] == "auto"
    # A resumed run keeps what its checkpoint says, except how long, on how many cores and on
    # which backend.
    s.backend = 'numpy'
    assert flags_of(s, resume=True) == ["--generations", str(s.generations), "--backend", "numpy",
                                        "--workers", "2"]


def test_the_panels_defaults_run_the_engines_defaults_exactly(walker, ext):
    flags = ext("properties.presets").settings_flags(walker().creeper)
    engine = ext("creeper_addon.evolve").EvolveSettings()
    given = {flag: flags[k + 1] for k, flag in enumerate(flags) if flag.startswith("--")}
    assert given["--mutation"] == "0.35" and float(given["--mutation"]) == engine.mu_mut
    assert int(given["--final-trials"]) == engine.final_trials
    assert float(given["--crossover"]) == engine.mu_cross
    assert float(given["--energy-weight"]) == engine.energy_weight
    assert float(given["--bump-height"]) == engine.terrain.bump_height
    assert float(given["--roughness"]) == engine.terrain.roughness
    assert float(given["--seconds"]) == engine.seconds


def test_friction_reaches_the_flags_infinite_by_default_and_a_preset_makes_it_the_papers(
        walker, ext):
    presets = ext("properties.presets")
    engine = ext("creeper_addon.evolve").EvolveSettings
    s = walker().creeper
    properties = bpy.types.Object.bl_rna.properties["creeper"].fixed_type.properties
    assert properties["friction_infinite"].description.startswith(
        "Infinite: the paper's sticky contacts")
    assert len(properties["friction"].description) > 20
    flags = presets.settings_flags(s)
    assert s.friction_infinite and flags[flags.index("--friction") + 1] == "inf"
    assert ext("creeper_addon.cmd_evolve").settings_from_flags(flags).physics == engine().physics
    s.friction_infinite, s.friction = False, 0.6
    flags = presets.settings_flags(s)
    assert flags[flags.index("--friction") + 1] == "0.6"
    assert ext("creeper_addon.cmd_evolve").settings_from_flags(flags).physics.friction == 0.6
    bpy.ops.creeper.settings_preset(preset='PAPER')
    assert s.friction_infinite


def test_a_loaded_runs_friction_is_set_on_the_panel_finite_or_infinite(walker, ext):
    presets = ext("properties.presets")
    settings = ext("creeper_addon.evolve").EvolveSettings
    physics = ext("creeper_addon.physics").PhysicsParams
    s = walker().creeper
    assert presets.apply_settings(s, settings(physics=physics(friction=0.3))) == []
    assert not s.friction_infinite and s.friction == pytest.approx(0.3)
    assert presets.apply_settings(s, settings()) == []
    assert s.friction_infinite and s.friction == pytest.approx(0.3), "μ kept for next time"
