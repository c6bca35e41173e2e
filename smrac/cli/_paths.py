"""The command line's output paths, checked before a long run rather than after it: ``--out`` (a CSV or a
table) and ``--figures`` (a folder), for ``run``, ``sweep`` and ``worst`` alike. Each failure is a ConfigError
naming the flag's field."""

from __future__ import annotations

import os
import pathlib
import tempfile

from smrac.errors import ConfigError

__all__ = ["check_output_paths", "probe_directory", "probe_out"]


def check_output_paths(out: str | None, figures: str | None) -> None:
    """Refuse unwritable outputs before a long run, not after it."""
    if out is not None:
        path = pathlib.Path(out)
        if path.is_dir():
            raise ConfigError("out", out, "is a directory; give a file name")
        if not path.parent.is_dir():
            raise ConfigError("out", out, f"its folder {str(path.parent)!r} does not exist")
    if figures is not None and pathlib.Path(figures).exists() and not pathlib.Path(figures).is_dir():
        raise ConfigError("figures", figures, "exists and is not a directory")


def probe_out(out: str, probe: pathlib.Path | None = None) -> None:
    """Open ``out`` as ``run --out`` opens it (:func:`smrac.recorder.open_csv`: a header written and
    flushed), so that a read-only or missing place, /dev/full or a full disk is a ConfigError naming
    ``out`` now rather than a traceback after the run. A file the probe created is removed again;
    an ``out`` already there is left as run's is (truncated to a header), for the command to overwrite.

    ``probe``: the file to write instead of ``out`` itself, in its folder, for a writer that
    renames its result into place (a sweep's table), so that an ``out`` already there stays whole.
    """
    from smrac.recorder import open_csv

    target = pathlib.Path(out) if probe is None else probe
    created = not target.exists()
    try:
        open_csv(target, field="out").close()
    except ConfigError as exc:
        raise ConfigError("out", out, exc.reason) from None
    except OSError as exc:  # the close's flush: nothing is left to flush after open_csv's own
        raise ConfigError("out", out, f"cannot be written ({exc.strerror or exc})") from None
    finally:
        if created and target.is_file():
            target.unlink()


def probe_directory(directory: str) -> None:
    """Create ``directory`` and write, flush and remove a file in it: ConfigError if either fails."""
    path = pathlib.Path(directory)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("figures", directory, f"cannot be created ({exc.strerror or exc})") from exc
    try:
        with tempfile.TemporaryFile(dir=path) as probe:
            probe.write(b"\x89PNG probe")
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as exc:
        raise ConfigError("figures", directory, f"cannot be written ({exc.strerror or exc})") from exc
