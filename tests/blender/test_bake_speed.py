"""The bake benchmark: 1,000 frames of a 40-line creature (issue 5 asks for under a second).

It asserts what a long bake must produce, and prints the time (run with -s to see it); time is
not asserted, since CI machines vary. The creature is a 20-point truss with a random network.
"""

import json
import time

import bpy
import numpy as np

from tests.blender.test_bake import fcurves

FRAMES = 1000


def truss_text():
    out = ["name truss"]
    out += [f"point {0.25 * k} 0.0" for k in range(10)] + [f"point {0.25 * k} 0.3"
                                                          for k in range(10)]
    lines = [(k, k + 1) for k in range(9)] + [(10 + k, 11 + k) for k in range(9)]
    lines += [(k, 10 + k) for k in range(10)]
    muscles = [(k, 11 + k) for k in range(9)] + [(k + 1, 10 + k) for k in range(3)]
    out += [f"line {i} {j}" for i, j in lines] + [f"muscle {i} {j}" for i, j in muscles]
    return "\n".join(out) + "\n"


def test_a_thousand_frames_of_forty_lines_are_keyed(ext):
    engine_model = ext("creeper_addon.model")
    controller = ext("creeper_addon.controller")
    genome = ext("creeper_addon.genome")
    model, _ = engine_model.parse_model(truss_text(), "truss.txt")
    assert model.n_lines == 40
    mesh = ext("operators.mesh_model").mesh_from_model(model, "truss")
    creature = bpy.data.objects.new("truss", mesh)
    bpy.context.collection.objects.link(creature)
    bpy.context.view_layer.objects.active = creature
    length = controller.genome_length(controller.n_inputs(model), 8, controller.n_outputs(model))
    genes = controller.random_genes(np.random.default_rng(1), 1, length)[0]
    creature.creeper.best_genome = json.dumps(genome.make_genome(model, genes, 8).to_dict())
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 24, 1.0
    settings = creature.creeper_bake
    settings.seconds, settings.ground, settings.camera = (FRAMES - 1) / 24, 'FLAT', True

    began = time.perf_counter()
    run = ext("operators.bake").bake(bpy.context, creature, settings)
    total = time.perf_counter() - began

    rig = next(o for o in bpy.data.objects
               if o.type == 'ARMATURE' and o.get("creeper_bake_of") == creature)
    assert len(rig.data.bones) == 40
    assert (scene.frame_start, scene.frame_end) == (1, FRAMES)
    curves = fcurves(rig)
    assert len(curves) == 40 * 8
    assert all(len(fcurve.keyframe_points) == FRAMES for fcurve in curves)
    print(f"\nbake of {FRAMES} frames x 40 lines on Blender {bpy.app.version_string}: "
          f"{run['seconds']['build']:.3f} s to build rig, keys, ground, body and camera; "
          f"{run['seconds']['simulate']:.3f} s simulating {settings.seconds:.1f} s; "
          f"{total:.3f} s in all")
