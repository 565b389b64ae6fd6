"""Atomic writes behave as a plain open() would for the user's files: mode, links, devices."""

import os
import stat

import pytest

from creeper_addon.fileio import write_text_atomic


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_a_new_file_gets_the_umasks_mode_and_no_temporary_is_left(tmp_path, umask_022):
    path = tmp_path / "traj.json"
    write_text_atomic(path, "{}\n")
    assert path.read_text() == "{}\n" and mode(path) == 0o644
    assert os.listdir(tmp_path) == ["traj.json"]


def test_a_replaced_file_keeps_its_mode(tmp_path, umask_022):
    path = tmp_path / "best.json"
    path.write_text("old")
    os.chmod(path, 0o640)
    write_text_atomic(path, "new")
    assert path.read_text() == "new" and mode(path) == 0o640


def test_a_symbolic_link_is_written_through(tmp_path):
    target = tmp_path / "shared" / "real.json"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_text_atomic(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


def test_what_is_not_a_regular_file_is_refused_and_left_alone(tmp_path):
    folder = tmp_path / "out.json"
    folder.mkdir()
    with pytest.raises(OSError, match="not a regular file"):
        write_text_atomic(folder, "{}")
    assert folder.is_dir() and os.listdir(folder) == [] and os.listdir(tmp_path) == ["out.json"]


def test_a_file_that_cannot_be_made_is_named_in_the_error_not_its_temporary(tmp_path):
    target = tmp_path / "missing" / "history.json"
    with pytest.raises(OSError) as caught:
        write_text_atomic(target, "{}")
    assert caught.value.filename == str(target)
