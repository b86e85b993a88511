"""The one atomic writer: whole file or none, with the mode a plain open() gives."""

import os
import stat

import pytest

from omnimpc.atomic import atomic_path, default_mode


def test_written_whole_with_a_plain_files_mode(tmp_path):
    target = tmp_path / "report.md"
    with atomic_path(target) as tmp, open(tmp, "w") as fh:
        fh.write("x")
    assert target.read_text() == "x"
    # what open(path, "w") creates here, independently of atomic_path
    with open(tmp_path / "plain", "w") as fh:
        fh.write("y")
    assert stat.S_IMODE(target.stat().st_mode) == stat.S_IMODE(
        (tmp_path / "plain").stat().st_mode) == default_mode()
    os.chmod(target, 0o640)  # an existing file keeps its mode
    with atomic_path(target) as tmp:
        tmp.write_text("z")
    assert stat.S_IMODE(target.stat().st_mode) == 0o640 and target.read_text() == "z"


def test_a_failure_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "metrics.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("producer failed")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]
