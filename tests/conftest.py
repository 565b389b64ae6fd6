"""What the engine tests share."""

import os
import shutil

import pytest

WORM = os.path.join(os.path.dirname(os.path.abspath(__file__)), "worm.txt")
"""A four-point inchworm with two muscles: small enough that a generation takes milliseconds."""


@pytest.fixture
def worm_file(tmp_path):
    """A copy of the worm's model file of the test's own."""
    return str(shutil.copy(WORM, tmp_path / "worm.txt"))
