"""Creeper engine: particles and lines, continuous collisions with sticky contacts, a feed-forward
controller and a 16-bit genetic algorithm (see DESIGN.md). numpy only; never imports bpy."""

__version__ = "0.1.0"
