"""dataset_tools.files: the target is the old file or the whole new one; no temporary stays."""

from __future__ import annotations

import os
import stat

import pytest

from dataset_tools.files import write_atomic, write_bytes_atomic, write_text_atomic


def test_text_and_bytes_reach_the_target_and_nothing_else_stays(tmp_path):
    text_path, bytes_path = tmp_path / "a.json", tmp_path / "b.bin"
    assert write_text_atomic(text_path, '{"é": 1}\n') == text_path
    assert write_bytes_atomic(bytes_path, b"\x00\x01\xff") == bytes_path
    assert text_path.read_bytes() == '{"é": 1}\n'.encode()
    assert bytes_path.read_bytes() == b"\x00\x01\xff"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.bin"]


def test_replaces_existing_file_and_accepts_str_path(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old")
    assert write_text_atomic(str(path), "new") == path
    assert path.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_writer_gets_a_hidden_temporary_beside_the_target_with_the_suffix(tmp_path):
    seen = []

    def write(tmp):
        seen.append(tmp)
        assert tmp.is_file() and tmp.stat().st_size == 0  # created by mkstemp, descriptor closed
        tmp.write_bytes(b"png")

    write_atomic(tmp_path / "fig.png", write, suffix=".png")
    (tmp,) = seen
    assert tmp.parent == tmp_path and tmp.name.startswith(".fig.png.") and tmp.name.endswith(".partial.png")
    assert tmp.suffix == ".png"  # what matplotlib's savefig or an OpenCV writer reads the format from
    assert not tmp.exists() and (tmp_path / "fig.png").read_bytes() == b"png"


def test_default_suffix_is_partial(tmp_path):
    seen = []
    write_atomic(tmp_path / "x.mcap", lambda tmp: (seen.append(tmp), tmp.write_bytes(b"m")))
    assert seen[0].name.endswith(".partial")


@pytest.mark.parametrize("error", [ValueError("bad input"), KeyboardInterrupt()])
def test_failed_writer_keeps_the_old_target_and_leaves_no_temporary(tmp_path, error):
    path = tmp_path / "clip.mcap"
    path.write_bytes(b"old content")
    seen = []

    def write(tmp):
        seen.append(tmp)
        tmp.write_bytes(b"half of the new")
        raise error

    with pytest.raises(type(error)):
        write_atomic(path, write, suffix=".mcap")
    assert path.read_bytes() == b"old content"
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mcap"]
    assert seen and not seen[0].exists()


def test_failed_writer_without_earlier_target_writes_nothing(tmp_path):
    def write(tmp):
        tmp.unlink()  # a writer that removes the temporary before failing must not hide its error
        raise RuntimeError("cannot open writer")

    with pytest.raises(RuntimeError, match="cannot open writer"):
        write_atomic(tmp_path / "v.avi", write, suffix=".avi")
    assert not list(tmp_path.iterdir())


def test_missing_parent_folder_is_not_created(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_text_atomic(tmp_path / "missing" / "a.txt", "x")
    assert not (tmp_path / "missing").exists()


def test_file_mode_follows_the_umask_not_mkstemps_0600(tmp_path):
    old = os.umask(0o027)
    try:
        path = write_text_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
