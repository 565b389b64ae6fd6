"""The model text format: reading, writing, and every validation error with its file and line."""

import numpy as np
import pytest

from creeper_addon.model import Model, ModelError, format_model, parse_model, read_model, write_model
from pathlib import Path

MODELS = Path(__file__).parent.parent / "models"
GOOD = """# a test creature
name tester
point 0 1
point 1 1 2.5
point 0.5 2 fixed
line 0 1
muscle 1 2 0.25
line 2 0
"""


def test_reads_points_lines_masses_and_muscles():
    model, warnings = parse_model(GOOD, "t.txt")
    assert warnings == []
    assert model.name == "tester"
    assert model.points.tolist() == [[0, 1], [1, 1], [0.5, 2]]
    assert model.mass[:2].tolist() == [1.0, 2.5] and np.isinf(model.mass[2])
    assert model.lines.tolist() == [[0, 1], [1, 2], [2, 0]]
    assert model.muscle.tolist() == [False, True, False]
    assert model.rigidity[1] == 0.25


@pytest.mark.parametrize("path", sorted(MODELS.glob("*.txt")), ids=lambda p: p.stem)
def test_round_trip_is_exact_for_bundled_and_odd_values(path, tmp_path):
    model, _ = read_model(path)
    again, _ = parse_model(format_model(model), "again.txt")
    assert again == model
    odd = Model("odd", [[0.1 + 0.2, 1 / 3], [1e-7, -2.5e3 / 7]], [[0, 1]], mass=[0.3, np.inf],
                muscle=[True], rigidity=[0.123456789])
    write_model(odd, tmp_path / "odd.txt")
    assert read_model(tmp_path / "odd.txt")[0] == odd


@pytest.mark.parametrize("path", sorted(MODELS.glob("*.txt")), ids=lambda p: p.stem)
def test_bundled_creatures_are_valid_and_sized(path):
    model, warnings = read_model(path)
    assert warnings == []
    assert 7 <= model.n_points <= 60
    assert model.n_muscles >= 2


ERRORS = [
    ("point 0 0\nbone 0 1\n", 2, "unknown keyword 'bone'"),
    ("point 0 0 1 2\n", 1, "point takes 2 to 3 values, got 4"),
    ("point 0\n", 1, "point takes 2 to 3 values, got 1"),
    ("point 0 0\npoint 1 0\nline 0\n", 3, "line takes 2 to 3 values, got 1"),
    ("point 0 zero\n", 1, "y 'zero' is not a number"),
    ("point 0 0 heavy\n", 1, "mass 'heavy' is not a number"),
    ("point 0 0\npoint 1 0\nline 0 x\n", 3, "point index 'x' is not a whole number"),
    ("point nan 0\n", 1, "x 'nan' is not a finite number"),
    ("point 0 inf\n", 1, "y 'inf' is not a finite number"),
    ("point 0 0\npoint 1 0\nline 0 1 nan\n", 3, "rigidity 'nan' is not a finite number"),
    ("point 0 0\npoint 1 0\nline 0 2\n", 3, "line 0 refers to point 2, but the points are numbered 0 to 1"),
    ("point 0 0\npoint 1 0\nline 0 -1\n", 3, "refers to point -1"),
    ("point 0 0\npoint 1 0\nline 1 1\n", 3, "line 0 goes from point 1 to itself"),
    ("point 0 0\npoint 1 0\nline 0 1\n\nmuscle 1 0\n", 5, "line 1 duplicates line 0"),
    ("point 0 0\npoint 0 0\nline 0 1\n", 3, "line 0 between points 0 and 1 has zero length"),
    ("point 0 0\npoint 1 0 -2\nline 0 1\n", 2, "point 1 has mass -2; a mass must be positive"),
    ("point 0 0 0\npoint 1 0\nline 0 1\n", 1, "point 0 has mass 0"),
    ("point 0 0 1e-320\npoint 1 0\nline 0 1\n", 1, "a mass must be from 1e-06 to 1e+06 kg"),
    ("point 0 0\npoint 1 0 2e6\nline 0 1\n", 2,
     "point 1 has mass 2e+06; a mass must be from 1e-06 to 1e+06 kg"),
    ("point 0 0\npoint 1e308 0\nline 0 1\n", 2, "point 1 lies 1e+308 m from the origin"),
    ("# nothing\n\n", 2, "the model has no points"),
    ("point 0 0\npoint 1 0\n", 2, "the model has no lines"),
    ("point 0 0\npoint 1 0\npoint 3 0\npoint 4 0\nline 0 1\nline 2 3\n", 3,
     "the model is in 2 disconnected pieces; points 2, 3 are not connected to point 0"),
    ("point 0 0\npoint 1 0\nline 0 1 1.5\n", 3, "rigidity must be in (0, 1]"),
    ("point 0 0\npoint 1 0\npoint 0 1\nline 0 1\n# a line that holds nothing\nline 1 2 0\n", 6,
     "line 1 has rigidity 0; rigidity must be in (0, 1]"),
    ("point 0 0 fixed\npoint 1 0 fixed\nline 0 1\n", 3, "every point is fixed"),
    ("point 0 0\npoint 1 0\nline 0 9223372036854775808\n", 3,
     "point index 9223372036854775808 is out of range"),
    # Only \n, \r\n and \r end a line: a form feed or a Unicode line separator does not.
    ("point 0 1\n\x0c\npoint 0 0\nmuscle 0 1\nline 0 7\n", 5, "refers to point 7"),
    ("point 0 1 # hip\u2028 mass in kg\npoint 0 0\nmuscle 0 1\nline 1 2\n", 4,
     "refers to point 2"),
    ("point 0 1\rpoint 0 0\rmuscle 0 1\rline 0 5\r", 4, "refers to point 5"),
]


@pytest.mark.parametrize("text,lineno,message", ERRORS, ids=[e[2][:30] for e in ERRORS])
def test_each_validation_error_names_file_and_line(text, lineno, message):
    with pytest.raises(ModelError) as caught:
        parse_model(text, "bad.txt")
    assert str(caught.value).startswith(f"bad.txt:{lineno}: ")
    assert message in str(caught.value)


def test_errors_name_the_offending_elements():
    with pytest.raises(ModelError) as caught:
        parse_model("point 0 0\npoint 0 0\npoint 1 1\nline 0 2\nline 0 1\n", "z.txt")
    assert caught.value.lines == (1,) and caught.value.points == (0, 1)


def test_a_model_without_muscles_warns_that_it_cannot_walk():
    model, warnings = parse_model("point 0 0\npoint 1 0\nline 0 1\n", "still.txt")
    assert warnings == ["still.txt:3: warning: the model has no muscles, so it cannot walk"]


def test_unreadable_file_is_a_model_error(tmp_path):
    with pytest.raises(ModelError, match="cannot read model"):
        read_model(tmp_path / "missing.txt")
    (tmp_path / "latin1.txt").write_bytes(b"point 0 1\npoint 0 \xe9 0\nline 0 1\n")
    with pytest.raises(ModelError) as caught:
        read_model(tmp_path / "latin1.txt")
    assert str(caught.value) == (f"{tmp_path / 'latin1.txt'}:2: not UTF-8 text (byte 0xe9): "
                                 "save the model as UTF-8")
    (tmp_path / "mac.txt").write_bytes(b"point 0 1\rpoint 0 0\rline 0 1 # caf\xe9\r")
    with pytest.raises(ModelError, match=r"mac.txt:3: not UTF-8 text"):
        read_model(tmp_path / "mac.txt")
    # After a byte-order mark the bad byte and its line are still the file's own.
    for name, data, where in (
            ("bom.txt", b"\xef\xbb\xbfname a\npoint 0 0\n\xff\n", "3: not UTF-8 text (byte 0xff)"),
            ("bom2.txt", b"\xef\xbb\xbf\xc3\xa9\xc3\xa9\xff\n", "1: not UTF-8 text (byte 0xff)")):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ModelError) as caught:
            read_model(tmp_path / name)
        assert str(caught.value).startswith(f"{tmp_path / name}:{where}")


def test_a_file_saved_by_windows_tools_reads_the_same(tmp_path):
    """A UTF-8 byte-order mark and CRLF line ends, as Notepad writes them."""
    text = "name tri\npoint 0 0\npoint 1 0\npoint 0.5 1\nline 0 1\nline 1 2\nmuscle 2 0\n"
    path = tmp_path / "tri.txt"
    path.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode("utf-8"))
    model, _ = read_model(path)
    assert format_model(model) == format_model(parse_model(text, "tri.txt")[0])
