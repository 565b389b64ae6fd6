"""Creeper engine: particles and lines, continuous collisions with sticky contacts, a feed-forward
controller and a 16-bit genetic algorithm. numpy only; never imports bpy.

docs/equations.md maps every equation of the paper to the function that computes it;
docs/formats.md describes the files and the command line."""

__version__ = "0.1.0"
