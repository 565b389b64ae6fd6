"""The Style settings in Blender (issue 17): a sub-panel of Evolve with a tooltip each, presets
that use them (Paper keeps none), flags the engine takes, and a real run whose champion's speed
and tilt, shares and diagnosis reach the creature's properties and are saved with the .blend."""

import importlib.util
import json
import os

import bpy
import pytest

STYLE = ("target_speed", "speed_unit", "upright_weight", "regularity_weight",
         "smoothness_weight")
HERE = os.path.dirname(os.path.abspath(__file__))


def tiny(obj, **settings):
    values = dict(population=6, generations=2, seconds=2.0, workers=1, seed=3)
    values.update(settings)
    for name, value in values.items():
        setattr(obj.creeper, name, value)
    return obj


def flags_settings(ext, obj):
    """The engine's settings for the object's flags, as `evolve` would parse them."""
    flags = ext("properties.presets").settings_flags(obj.creeper)
    return ext("creeper_addon.cmd_evolve").settings_from_flags(flags)


def test_style_settings_are_off_by_default_with_a_tooltip_each(walker, ext):
    engine = ext("creeper_addon.settings").EvolveSettings()
    assert flags_settings(ext, walker()).style == engine.style
    properties = bpy.types.Object.bl_rna.properties["creeper"].fixed_type.properties
    for name in STYLE:
        assert len(properties[name].description) > 20, name
    panel = bpy.types.CREEPER_PT_evolve_style
    assert panel.bl_parent_id == "CREEPER_PT_evolve" and tuple(panel.settings) == STYLE


def test_presets_walk_run_careful_use_the_style_terms_and_paper_none(walker, ext):
    obj = walker()
    s = obj.creeper
    for preset, speed in (('WALK', 0.5), ('RUN', 1.5), ('CAREFUL', 0.25)):
        assert bpy.ops.creeper.settings_preset(preset=preset) == {'FINISHED'}
        style = flags_settings(ext, obj).style
        assert style.target_speed == pytest.approx(speed) and style.speed_unit == "bodies"
        assert style.upright_weight > 0
    careful = flags_settings(ext, obj).style
    assert careful.regularity_weight > 0 and careful.smoothness_weight > 0
    assert bpy.ops.creeper.settings_preset(preset='PAPER') == {'FINISHED'}
    paper = flags_settings(ext, obj)
    ga = ext("creeper_addon.ga")
    assert paper.style == ext("creeper_addon.style").StyleParams()
    assert (paper.mu_mut, paper.mu_cross, paper.elites) == (ga.MU_MUT, ga.MU_CROSS, ga.ELITES)
    assert (paper.population, paper.generations, paper.seconds, paper.final_trials) == \
        (50, 100, 30.0, 0)
    assert paper.pairs is False          # symmetric controllers are the paper's future work (§7)
    assert s.speed_unit == 'METRES'


def test_a_walk_run_reports_its_champion_to_the_panel_and_the_blend(walker, ext, tmp_path):
    obj = tiny(walker())
    bpy.ops.creeper.settings_preset(preset='WALK')
    tiny(obj)
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    s = obj.creeper
    assert s.status == 'DONE'
    with open(os.path.join(s.run_dir, "checkpoint.json")) as f:
        assert json.load(f)["settings"]["style"]["target_speed"] == pytest.approx(0.5)
    last = json.loads(s.history)["summary"][-1]
    assert s.champion_speed == pytest.approx(last["champion"]["speed"], abs=1e-6)
    assert s.champion_body_speed == pytest.approx(last["champion"]["body_speed"], abs=1e-6)
    assert s.champion_tilt == pytest.approx(last["champion"]["tilt"], abs=1e-4)
    assert s.unphysical_share == pytest.approx(last["unphysical"])
    assert s.backwards_share == pytest.approx(last["backwards"])
    assert s.fell_share == pytest.approx(last["fell"])
    path = str(tmp_path / "walk.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    assert bpy.data.objects["walker"].creeper.champion_speed == pytest.approx(
        last["champion"]["speed"], abs=1e-6)


def centipede_text():
    """The engine tests' 120-point centipede (tests/test_style.py), not a copy of it."""
    spec = importlib.util.spec_from_file_location(
        "engine_style_tests", os.path.join(os.path.dirname(HERE), "test_style.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.centipede_text()


def test_a_centipede_that_scores_nothing_shows_why_in_the_panel(tmp_path, ext):
    model = tmp_path / "centipede.txt"
    model.write_text(centipede_text())
    assert bpy.ops.import_scene.creeper_model(filepath=str(model)) == {'FINISHED'}
    obj = bpy.context.active_object
    tiny(obj, generations=1, seconds=3.0, population=8)
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    s = obj.creeper
    # Drawn long and low (12 cm high, 2.37 m long), it falls only by turning; most of its random
    # networks stretch its lines past the limits.
    shares = {"unphysical": s.unphysical_share, "fell": s.fell_share,
              "backwards": s.backwards_share}
    assert s.best <= 0 and s.unphysical_share >= 0.5
    # The commonest cause, and what helps with it.
    what, helps = ext("creeper_addon.style").HINTS[max(shares, key=shares.get)]
    assert what in s.diagnosis and helps in s.diagnosis
