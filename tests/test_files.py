"""smrac.files.write_atomically: a file written whole or not at all, into a temporary file of its own.

Oracles: the file system itself (the target's bytes, mode and the folder's listing after each case).
"""

from __future__ import annotations

import os
import pathlib
import threading

import pytest

from smrac.files import write_atomically


def _temporary(path: pathlib.Path) -> pathlib.Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{threading.get_ident()}")


def test_a_failed_write_leaves_the_earlier_file_whole(tmp_path: pathlib.Path) -> None:
    target = tmp_path / "table.csv"
    write_atomically(target, lambda p: p.write_text("first"))

    def half(p: pathlib.Path) -> None:
        p.write_text("half a")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        write_atomically(target, half)
    assert target.read_text() == "first" and sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_a_link_planted_at_the_temporary_name_is_not_followed(tmp_path: pathlib.Path) -> None:
    """The temporary name is predictable (process and thread): a link left there would have had the write
    go through it into another file (the result cache's entries went through tempfile's random names)."""
    victim, target = tmp_path / "victim", tmp_path / "entry.json"
    victim.write_text("keep")
    _temporary(target).symlink_to(victim)
    write_atomically(target, lambda p: p.write_text("{}"), mode=0o600)
    assert victim.read_text() == "keep" and target.read_text() == "{}"
    assert not target.is_symlink() and target.stat().st_mode & 0o777 == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["entry.json", "victim"]


def test_the_default_mode_is_the_umasks(tmp_path: pathlib.Path) -> None:
    umask = os.umask(0o022)
    try:
        write_atomically(tmp_path / "a", lambda p: p.write_text("x"))
    finally:
        os.umask(umask)
    assert (tmp_path / "a").stat().st_mode & 0o777 == 0o644
