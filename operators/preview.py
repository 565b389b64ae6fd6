"""Placeholder: filled in by helper B."""

CLASSES = ()
