"""The main job: evolve a bundled creature in real Blender, bake the gait, save the .blend, render it.

    python demo.py [--out DIR] [--creature quadruped] [--generations 60] [--population 50] ...

Run it with a Python that has the `bpy` module (Blender as a Python module, from PyPI). It loads the
add-on from this folder and drives it the way a render farm would: `creeper.evolve` runs to the end
in background mode, `creeper.bake` keys the gait, and Blender renders the follow camera's shot.
Everything lands in one output folder, whose path it prints last:

    creature.blend      the scene: creature, rig and animation, ground, camera, light
    frames/0001.png...  the rendered animation (Workbench), and gait.mp4 made from them
    poster.png          one frame from the middle of the walk
    filmstrip.png       six frames over one stride, like the paper's Figure 6
    fitness.png         the fitness graph (best and mean fitness per generation)
    run/                the evolution's files: best.json, history.json, checkpoint.json
    blender.log         Blender's own messages
    dist/, blender-user/  the extension .zip built from this folder, and the Blender user
                        folders it was installed into (so the tester's own Blender is untouched)
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import sys
import threading
import time

import numpy as np

from creeper_addon.bundled import bundled_model_paths

REPO = os.path.dirname(os.path.abspath(__file__))
ADDON = "creeper"
SHADOW_DIRECTION = (0.3, 0.8, 0.5)
"""Workbench's light direction for shadows: chosen by rendering the bake's follow shot, where it
casts a foot's shadow a little behind and beside the foot, on the ground the camera sees."""


def parse_args(argv=None):
    parser = argparse.ArgumentParser(prog="python demo.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=os.path.join(REPO, "out", "demo"),
                        help="output folder (default: out/demo in this folder)")
    parser.add_argument("--creature", default="quadruped",
                        help="a bundled creature: a model name in models/ (default: quadruped, whose gait "
                        "reads best on screen)")
    parser.add_argument("--generations", type=int, default=50, help="default: 50")
    parser.add_argument("--population", type=int, default=50,
                        help="individuals per generation (default: 50, the paper's)")
    parser.add_argument("--trial-seconds", type=float, default=30.0,
                        help="simulated seconds per individual per generation (paper: 30)")
    parser.add_argument("--seed", type=int, default=0, help="evolution seed")
    parser.add_argument("--workers", type=int, default=0,
                        help="evolution processes (0: one per core)")
    parser.add_argument("--bake-seconds", type=float, default=10.0,
                        help="seconds of gait to bake and render")
    parser.add_argument("--fps", type=int, default=24, help="frame rate of the bake (default: 24)")
    parser.add_argument("--resolution", type=int, nargs=2, default=(960, 540),
                        metavar=("WIDTH", "HEIGHT"), help="render size (default: 960 540)")
    parser.add_argument("--no-video", action="store_true", help="PNG frames only")
    args = parser.parse_args(argv)
    models = [os.path.basename(p)[:-4] for p in bundled_model_paths()]
    if args.creature not in models:
        parser.error(f"unknown creature {args.creature!r}; bundled: {', '.join(models)}")
    for name in ("generations", "population", "fps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be at least 1")
    if args.bake_seconds <= 0 or args.trial_seconds <= 0:
        parser.error("--bake-seconds and --trial-seconds must be positive")
    if min(args.resolution) < 4:
        parser.error("--resolution must be at least 4 by 4 pixels")
    return args


class Progress:
    """Progress lines on the real stdout, while Blender's own chatter goes to blender.log."""

    def __init__(self, log_path):
        sys.stdout.flush()
        self.began = time.monotonic()
        sys.stderr.flush()
        self.out = os.fdopen(os.dup(1), "w", buffering=1)
        self.err = os.dup(2)
        self.log = open(log_path, "w")
        os.dup2(self.log.fileno(), 1)
        os.dup2(self.log.fileno(), 2)
        self.lock = threading.Lock()

    def say(self, text):
        elapsed = time.monotonic() - self.began
        with self.lock:
            self.out.write(f"[{int(elapsed) // 60:2d}:{int(elapsed) % 60:02d}] {text}\n")

    def close(self):
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(self.out.fileno(), 1)
        os.dup2(self.err, 2)
        self.log.close()


def install_addon(bpy, out):
    """Build the extension from this folder with Blender's own tool and install it the way a user
    does (Blender's user folders point into the output folder, so nothing else is touched)."""
    sys.path.insert(0, os.path.join(REPO, "tools"))
    import build_extension
    archive = build_extension.build(os.path.join(out, "dist"))
    result = bpy.ops.extensions.package_install_files(filepath=archive, repo="user_default",
                                                      enable_on_install=True)
    if result != {'FINISHED'}:
        raise SystemExit(f"demo: installing {archive} failed")
    return importlib.import_module("bl_ext.user_default." + ADDON)


def watch_generations(progress, runs_root, before, total, stop):
    """Report each finished generation from the run folder's history.json (the engine's file;
    the operator is busy waiting on the process, so the disk is where progress shows)."""
    seen = 0
    while True:
        stopping = stop.wait(1.0)      # then one last look, for the generation that ended the run
        runs = [os.path.join(runs_root, d) for d in os.listdir(runs_root) if d not in before]
        for run in runs:
            try:
                with open(os.path.join(run, "history.json"), encoding="utf-8") as f:
                    history = json.load(f)
            except (OSError, ValueError):
                continue
            best, mean = history.get("best", []), history.get("mean", [])
            if len(best) > seen:
                seen = len(best)
                # The latest generation's, as the engine, the panel and best.json have it.
                progress.say(f"evolving: generation {seen}/{total}, best fitness "
                             f"{best[-1]:.2f} m, mean {mean[-1]:.2f} m")
        if stopping:
            return


def operator(call, what):
    """Run a Creeper operator; a failure ends the job with the operator's own message."""
    try:
        result = call()
    except RuntimeError as e:
        raise SystemExit(f"demo: {what} failed: {str(e).strip()}") from None
    if 'FINISHED' not in result:
        raise SystemExit(f"demo: {what} did not finish ({', '.join(result)})")


def set_video_output(render, path):
    settings = render.image_settings
    if hasattr(settings, "media_type"):  # Blender 5.0 split images and videos
        settings.media_type = 'VIDEO'
    settings.file_format = 'FFMPEG'
    render.ffmpeg.format = 'MPEG4'
    render.ffmpeg.codec = 'H264'
    render.ffmpeg.constant_rate_factor = 'MEDIUM'
    render.filepath = path


def encode_video(bpy, frames, fps, resolution, path):
    """gait.mp4 from the rendered PNGs, through Blender's own encoder (the sequencer)."""
    scene = bpy.data.scenes.new("Creeper Video")
    editor = scene.sequence_editor_create()
    strips = editor.strips if hasattr(editor, "strips") else editor.sequences
    strip = strips.new_image("frames", frames[0], 1, 1)
    for frame in frames[1:]:
        strip.elements.append(os.path.basename(frame))
    render = scene.render
    render.fps = fps
    render.resolution_x, render.resolution_y = resolution
    render.resolution_percentage = 100
    scene.frame_start, scene.frame_end = 1, len(frames)
    set_video_output(render, path)
    with bpy.context.temp_override(scene=scene):
        bpy.ops.render.render(animation=True, scene=scene.name)
    bpy.data.scenes.remove(scene)


def set_workbench(scene):
    """Workbench, with the cues that show a foot on the ground: shadows cast along
    SHADOW_DIRECTION and cavity shading darkening the creases where a foot meets it."""
    scene.render.engine = 'BLENDER_WORKBENCH'
    shading = scene.display.shading
    shading.light = 'STUDIO'
    shading.color_type = 'MATERIAL'     # the body's muscles and the ground's checks are materials
    shading.show_shadows = True
    shading.shadow_intensity = 0.6
    scene.display.light_direction = SHADOW_DIRECTION
    shading.show_cavity = True
    shading.cavity_type = 'BOTH'
    scene.display.render_aa = 'FXAA'
    scene.view_settings.view_transform = 'Standard'  # the materials' own colours
    scene.world.color = (0.42, 0.55, 0.72)  # Workbench draws the world colour as the sky


def walk_points(bpy, creature, frames):
    """(F, P, 2): the creature's points in its drawing plane (local x, z) on every frame, from
    its evaluated mesh (the bake's rig moving it)."""
    scene = bpy.context.scene
    points = []
    for frame in frames:
        scene.frame_set(frame)
        mesh = creature.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        co = np.empty(3 * len(mesh.vertices))
        mesh.vertices.foreach_get("co", co)
        points.append(co.reshape(-1, 3)[:, [0, 2]])
    return np.array(points)


def read_png(bpy, path):
    """A PNG file as an (H, W, 4) uint8 array, row 0 at the top."""
    image = bpy.data.images.load(path)
    try:
        width, height = image.size
        pixels = np.empty(width * height * 4, np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    return np.flipud(np.rint(pixels.reshape(height, width, 4) * 255).astype(np.uint8))


def write_filmstrip(bpy, package, creature, scene, pngs, path):
    """filmstrip.png: frames of one stride of the rendered walk (see creeper_addon/filmstrip)."""
    engine = package.__name__ + ".creeper_addon."
    filmstrip = importlib.import_module(engine + "filmstrip")
    encode_png = importlib.import_module(engine + "png").encode_png
    write_bytes_atomic = importlib.import_module(engine + "fileio").write_bytes_atomic
    numbers = range(scene.frame_start, scene.frame_end + 1)
    period = filmstrip.stride_period(walk_points(bpy, creature, numbers), scene.render.fps)
    chosen = filmstrip.strip_frames(len(pngs), period, scene.render.fps)
    write_bytes_atomic(path, encode_png(filmstrip.compose([read_png(bpy, pngs[k])
                                                           for k in chosen])))
    return period


def main(argv=None) -> int:
    args = parse_args(argv)
    out = os.path.abspath(args.out)
    os.makedirs(os.path.join(out, "frames"), exist_ok=True)
    for old in os.listdir(os.path.join(out, "frames")):
        os.remove(os.path.join(out, "frames", old))
    # Read by Blender when bpy is imported.
    os.environ["BLENDER_USER_RESOURCES"] = os.path.join(out, "blender-user")
    progress = Progress(os.path.join(out, "blender.log"))
    try:
        return run(args, out, progress)
    finally:
        progress.close()


def run(args, out, progress) -> int:
    progress.say(f"loading Blender (bpy); installing the Creeper extension built from {REPO}")
    import bpy
    bpy.ops.wm.read_homefile(app_template="")
    for name in ("Cube", "Camera", "Light"):
        if name in bpy.data.objects:
            bpy.data.objects.remove(bpy.data.objects[name])
    package = install_addon(bpy, out)
    progress.say(f"Blender {bpy.app.version_string}; adding the bundled creature {args.creature}")
    operator(lambda: bpy.ops.creeper.add_model(model=args.creature), "adding the creature")
    creature = bpy.context.active_object
    settings = creature.creeper
    # The add-on's properties clamp what they are given: refuse what they would change.
    for flag, name, value in (("--population", "population", args.population),
                              ("--generations", "generations", args.generations),
                              ("--trial-seconds", "seconds", args.trial_seconds),
                              ("--seed", "seed", args.seed), ("--workers", "workers", args.workers)):
        prop = settings.bl_rna.properties[name]
        if value < prop.hard_min or value > prop.hard_max:
            side, bound = ("least", prop.hard_min) if value < prop.hard_min else ("most",
                                                                               prop.hard_max)
            raise SystemExit(f"demo: {flag} {value:g}: the {side} the add-on's {prop.name} "
                             f"takes is {bound:g}")
        setattr(settings, name, value)

    runs_root = importlib.import_module(package.__name__ + ".operators.run_setup").runs_root()
    before = set(os.listdir(runs_root))
    progress.say(f"evolving {args.generations} generations of {args.population} "
                 f"({args.trial_seconds:g} s per trial)")
    stop = threading.Event()
    watcher = threading.Thread(target=watch_generations, daemon=True,
                               args=(progress, runs_root, before, args.generations, stop))
    watcher.start()
    try:
        operator(lambda: bpy.ops.creeper.evolve(), "evolution")
    finally:
        stop.set()
        watcher.join()
    progress.say(f"evolution: {settings.message}")
    run_dir = os.path.join(out, "run")
    shutil.rmtree(run_dir, ignore_errors=True)
    shutil.copytree(settings.run_dir, run_dir)
    shutil.copyfile(os.path.join(run_dir, "fitness.png"), os.path.join(out, "fitness.png"))

    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = args.fps, 1.0
    bake = creature.creeper_bake
    bake.length, bake.seconds, bake.start_frame = 'SECONDS', args.bake_seconds, 1
    bake.ground, bake.terrain_seed = 'SEED', args.seed
    bake.camera = bake.light = True
    began = time.perf_counter()
    operator(lambda: bpy.ops.creeper.bake(), "baking")
    progress.say(f"baked frames {scene.frame_start}-{scene.frame_end} in "
                 f"{time.perf_counter() - began:.1f} s")

    render = scene.render
    set_workbench(scene)
    render.resolution_x, render.resolution_y = args.resolution
    render.resolution_percentage = 100
    render.image_settings.file_format = 'PNG'
    render.filepath = os.path.join(out, "frames", "")
    blend = os.path.join(out, "creature.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    progress.say(f"saved {blend}")

    count = scene.frame_end - scene.frame_start + 1
    rendered = []

    def on_frame(scene_, *_):
        rendered.append(scene_.frame_current)
        if len(rendered) % 24 == 0 or len(rendered) == count:
            progress.say(f"rendering: frame {len(rendered)}/{count}")

    bpy.app.handlers.render_write.append(on_frame)
    bpy.ops.render.render(animation=True)
    bpy.app.handlers.render_write.remove(on_frame)
    frames = [os.path.join(out, "frames", f"{f:04d}.png")
              for f in range(scene.frame_start, scene.frame_end + 1)]
    shutil.copyfile(frames[len(frames) // 2], os.path.join(out, "poster.png"))
    period = write_filmstrip(bpy, package, creature, scene, frames,
                             os.path.join(out, "filmstrip.png"))
    progress.say("filmstrip.png: " + (f"one stride of {period} frames" if period is not None
                                      else "no stride repeats; frames of the middle second"))
    if not args.no_video:
        encode_video(bpy, frames, args.fps, args.resolution, os.path.join(out, "gait.mp4"))
        progress.say("encoded gait.mp4")
    progress.say(f"done: {out}")
    print(out, file=progress.out)
    return 0


def exit_code(call) -> int:
    try:
        return call()
    except KeyboardInterrupt:
        print("demo: stopped", file=sys.stderr)
        return 130
    except SystemExit as e:
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
            return 1
        return e.code or 0


if __name__ == "__main__":
    code = exit_code(main)
    # bpy 4.2 as a module can crash in Python's own shutdown once add-on classes were
    # registered; every file is written and closed by now, so leave without that teardown.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
