"""The bake's shot reads as walking: its ground is a checkerboard of metre squares that travel
shows against, in its faces' materials, which Workbench, EEVEE and Cycles all render."""

import math
import os
import subprocess
import sys

import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FPS = 24
SIZE = (96, 54)
BIPED = os.path.join(ROOT, "tests", "cycle_creatures", "flatfoot-biped.txt")
"""The flat-footed biped, whose ground (three body lengths past its walk) spans the metres these
tests count."""


@pytest.fixture(scope="module")
def genome(tmp_path_factory):
    """A genome of the biped from the engine's shortest evolution (any gait will do)."""
    out = tmp_path_factory.mktemp("evolved")
    result = subprocess.run([sys.executable, "-m", "creeper_addon", "evolve",
                             BIPED, "--out", str(out),
                             "--population", "4", "--generations", "1", "--seconds", "1",
                             "--workers", "1"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return (out / "best.json").read_text()


def baked_biped(genome, ground='SEED'):
    """The biped baked for 2 s with its ground, camera and sun."""
    assert bpy.ops.import_scene.creeper_model(filepath=BIPED) == {'FINISHED'}
    creature = bpy.context.active_object
    creature.creeper.best_genome = genome
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    bake = creature.creeper_bake
    bake.length, bake.seconds, bake.ground, bake.terrain_seed = 'SECONDS', 2.0, ground, 3
    bake.camera = bake.light = True
    assert bpy.ops.creeper.bake() == {'FINISHED'}
    return creature


def face_colours(ground):
    """Each face of the ground's mesh: its centre (local) and its material's colour."""
    mesh = ground.data
    centres = np.array([p.center[:] for p in mesh.polygons])
    colours = np.array([mesh.materials[p.material_index].diffuse_color[:3]
                        for p in mesh.polygons])
    return centres, colours


def front_row_by_metre(ground):
    """The colours of the top faces just in front of the drawing plane, metre by metre along x:
    {metre index: set of colours}."""
    centres, colours = face_colours(ground)
    normals = np.array([p.normal[:] for p in ground.data.polygons])
    row = (normals[:, 2] > 0.5) & (centres[:, 1] < 0) & (centres[:, 1] > -0.1)
    metres = {}
    for x, colour in zip(centres[row, 0], colours[row]):
        metres.setdefault(math.floor(x), set()).add(tuple(np.round(colour, 4)))
    return metres


def assert_checks_change_every_metre(metres):
    whole = sorted(metres)[1:-1]             # the strip's ends may be parts of a metre
    assert len(whole) >= 4 and whole == list(range(whole[0], whole[-1] + 1))
    for m in whole:
        assert len(metres[m]) == 2, f"metre {m}: {metres[m]}"    # its light and dark tiles
    for m in whole[:-1]:
        assert not metres[m] & metres[m + 1], f"metres {m} and {m + 1} look alike"
    for m in whole[:-2]:
        assert metres[m] == metres[m + 2]


def test_the_baked_ground_is_a_checkerboard_of_metres_also_after_a_reload(tmp_path, genome):
    name = f"{baked_biped(genome).name} Ground"
    ground = bpy.data.objects[name]
    before = front_row_by_metre(ground)
    assert_checks_change_every_metre(before)
    path = str(tmp_path / "shot.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    after = front_row_by_metre(bpy.data.objects[name])
    assert after == before


def luminance(path):
    image = bpy.data.images.load(path)
    width, height = image.size
    pixels = np.empty(width * height * 4, np.float32)
    image.pixels.foreach_get(pixels)
    bpy.data.images.remove(image)
    rgb = pixels.reshape(height, width, 4)[..., :3]          # row 0 at the bottom
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


# EEVEE renders the same materials as Cycles (their Principled BSDF), but compiling its shaders
# on a machine without a GPU takes minutes: it was checked by hand, not on every run.
@pytest.mark.parametrize("engine", ['BLENDER_WORKBENCH', 'CYCLES'])
def test_every_render_engine_shows_the_checks_in_front_of_the_creature(tmp_path, genome,
                                                                      engine):
    creature = baked_biped(genome, ground='FLAT')
    scene = bpy.context.scene
    scene.render.engine = engine
    if engine == 'CYCLES':
        scene.cycles.samples, scene.cycles.use_denoising = 16, False
    scene.frame_set(scene.frame_start)
    scene.render.filepath = str(tmp_path / "frame.png")
    bpy.ops.render.render(write_still=True)
    picture = luminance(scene.render.filepath)
    # Points on the flat ground a quarter metre in front of the creature, away from the lines
    # between checks, where the camera sees them: on light and dark checks by turns along x.
    light, dark = [], []
    y = -0.25
    for x in np.arange(-3.0, 3.0, 0.1) + 0.05:
        if abs(x - round(x)) < 0.15:
            continue
        seen = world_to_camera_view(scene, scene.camera,
                                    creature.matrix_world @ Vector((x, y, 0.0)))
        if 0.05 < seen.x < 0.95 and 0.05 < seen.y < 0.95 and seen.z > 0:
            value = picture[int(seen.y * SIZE[1]), int(seen.x * SIZE[0])]
            (dark if (math.floor(x) + math.floor(y)) % 2 else light).append(value)
    assert light and dark
    # A ground of one colour measures 1.00 (+-0.02 over lighting and Cycles' noise).
    assert np.mean(light) > 1.1 * np.mean(dark), (np.mean(light), np.mean(dark))
