"""What the engine tests share: a creature small enough that a generation takes milliseconds."""

import pytest

# A four-point inchworm with two muscles.
WORM = """name worm
point 0 0
point 0.3 0.15
point 0.6 0
point 0.3 0.4
line 0 1
line 1 2
line 1 3
muscle 0 3
muscle 2 3
line 0 2 0.3
"""


@pytest.fixture
def worm_file(tmp_path):
    """The worm as a model file."""
    path = tmp_path / "worm.txt"
    path.write_text(WORM)
    return str(path)
