"""The live fitness graph: the engine draws it (creeper_addon.png, the paper's Figure 7: a dot per
individual per generation, best and mean as lines); here it becomes an image datablock, packed so
the .blend keeps it, and that image's preview, which the panel shows with template_icon."""

import json

import bpy
import numpy as np

from ..creeper_addon import png


def history_fitness(settings) -> list:
    """Every generation's fitness array from the saved history, [] if there is none."""
    if not settings.history:
        return []
    try:
        fitness = json.loads(settings.history)["fitness"]
    except (ValueError, KeyError, TypeError):
        return []
    return [np.asarray(generation, dtype=np.float64) for generation in fitness]


def update_graph(obj, fitness) -> None:
    """Draw `fitness` (history_fitness of obj) into `obj`'s graph image, made if needed."""
    settings = obj.creeper
    if not fitness:
        return
    rgba = np.asarray(png.render_fitness_graph(fitness))
    height, width = rgba.shape[:2]
    # Blender's images start at the bottom row, the engine's at the top.
    pixels = (np.ascontiguousarray(rgba[::-1]).astype(np.float32) / 255.0).ravel()
    image = settings.graph
    if image is None or tuple(image.size) != (width, height) or _shared(obj, image):
        image = bpy.data.images.new(f"Creeper Fitness {obj.name}", width, height, alpha=True)
        settings.graph = image
    image.pixels.foreach_set(pixels)
    image.update()
    image.pack()
    refresh_preview(image)


def _shared(obj, image) -> bool:
    """Whether another creature shows `image` too, as a Shift+D copy does until its own run
    draws a graph of its own."""
    return any(other.creeper.graph == image for other in bpy.data.objects if other is not obj)


def refresh_preview(image) -> None:
    """Copy the image into its preview, the only way to show a changing image in a panel."""
    width, height = image.size
    pixels = np.empty(width * height * 4, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    preview = image.preview_ensure()
    preview.image_size = (width, height)
    preview.image_pixels_float.foreach_set(pixels)

