"""The main job (demo.py) end to end, shrunk to seconds: evolve, bake, save, render, graph."""

import json
import os
import re
import struct
import subprocess
import sys

import bpy
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FPS = 12


def demo(*args):
    return subprocess.run([sys.executable, os.path.join(ROOT, "demo.py"), *args],
                          capture_output=True, text=True, timeout=600)


def pixels(path):
    """A PNG file's pixels, (H, W, 4) floats, as Blender reads it."""
    image = bpy.data.images.load(str(path))
    width, height = image.size
    values = np.empty(width * height * 4, np.float32)
    image.pixels.foreach_get(values)
    bpy.data.images.remove(image)
    return np.flipud(values.reshape(height, width, 4))


def test_demo_fills_one_folder_with_blend_frames_video_and_graph(tmp_path):
    out = tmp_path / "demo"
    result = demo("--out", str(out), "--creature", "biped", "--generations", "2", "--population", "6",
                  "--trial-seconds", "2", "--bake-seconds", "1", "--fps", str(FPS),
                  "--resolution", "96", "54")
    assert result.returncode == 0, result.stderr + result.stdout
    lines = result.stdout.splitlines()
    assert lines[-1] == str(out)
    assert all(re.match(r"\[ ?\d+:\d\d\] ", line) for line in lines[:-1])
    for step in ("evolving", "baked frames 1-13", "saved", "rendering: frame 13/13", "filmstrip",
                 "done"):
        assert any(step in line for line in lines), step
    assert "Traceback" not in result.stderr

    frames = sorted(os.listdir(out / "frames"))
    assert frames == [f"{k:04d}.png" for k in range(1, FPS + 2)]
    for png in (out / "fitness.png", out / "poster.png", out / "frames" / frames[0],
                out / "filmstrip.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Six frames of 96 x 54 in three columns and two rows, 4 pixels apart; its first tile is a
    # rendered frame, pixel for pixel.
    assert struct.unpack(">II", (out / "filmstrip.png").read_bytes()[16:24]) == (296, 112)
    strip = pixels(out / "filmstrip.png")
    assert any(np.array_equal(strip[:54, :96], pixels(out / "frames" / name)) for name in frames)
    assert not np.array_equal(strip[:54, :96], strip[:54, 100:196])
    assert (out / "gait.mp4").read_bytes()[4:8] == b"ftyp"
    best = json.loads((out / "run" / "best.json").read_text())
    assert len(json.loads((out / "run" / "history.json").read_text())["best"]) == 2

    bpy.ops.wm.open_mainfile(filepath=str(out / "creature.blend"))
    scene = bpy.context.scene
    creature = bpy.data.objects["biped"]
    rig = creature.modifiers[0].object
    assert rig.type == 'ARMATURE' and rig.animation_data.action is not None
    assert (scene.frame_start, scene.frame_end) == (1, FPS + 1)
    assert scene.camera.get("creeper_bake_of") == creature
    assert json.loads(creature.creeper.best_genome) == best
    assert bpy.data.objects["biped Ground"].type == 'MESH'


def test_demo_refuses_an_unknown_creature_without_a_traceback(tmp_path):
    result = demo("--out", str(tmp_path / "demo"), "--creature", "unicorn")
    assert result.returncode == 2
    assert re.search(r"unknown creature 'unicorn'; bundled: .*\bbiped\b", result.stderr)
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "demo").exists()
