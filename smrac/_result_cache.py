"""An on-disk cache of a pure command's result, keyed by everything the result depends on.

``smrac certify`` spends about 2 s on each call (numba's import and readiness, cvxpy's import and
solve, 24 000 sampled plant steps) to print the same verdict for the same inputs. :func:`cached` keeps
the result in ``$SMRAC_CACHE_DIR`` (else ``$XDG_CACHE_HOME/smrac``, else ``~/.cache/smrac``), under a
SHA-256 digest of:

- the kind of result and a version of this file's format (:data:`FORMAT`);
- the inputs, pickled (a frozen ``SimConfig`` pickles every field; a different value gives other bytes,
  so a change of any field misses);
- the bytes of every file the result reads (the URDF);
- the bytes and relative path of every ``.py`` file of the ``smrac`` package (any change of the code
  misses, whatever it touches);
- the versions of Python and of every package the figures go through (numpy, scipy, numba, llvmlite,
  cvxpy and its solvers), the platform and the host name (numba compiles for this CPU);
- every ``NUMBA_*`` and ``SMRAC_*`` environment variable.

It can return a stale verdict only if something outside this list changes the result, which is why the
list is the inputs of a pure function: the certificate reads nothing else (no clock, no randomness that is
not seeded from the inputs). ``SMRAC_NO_RESULT_CACHE=1`` turns it off (the test suite does, because tests
monkeypatch the library in-process, which no digest sees). An unreadable or corrupt entry is computed again
and overwritten; a cache that cannot be written is skipped silently.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import pathlib
import pickle
import platform
import sys
import tempfile
from collections.abc import Callable, Iterable
from typing import TypeVar

T = TypeVar("T")

FORMAT = 1  # bump when what is stored changes shape
PACKAGES = ("numpy", "scipy", "numba", "llvmlite", "cvxpy", "clarabel", "scs", "osqp", "ecos")
_SOURCES = pathlib.Path(__file__).resolve().parent  # the smrac package


def enabled() -> bool:
    """Whether results are cached (``SMRAC_NO_RESULT_CACHE`` unset, empty or 0)."""
    return os.environ.get("SMRAC_NO_RESULT_CACHE", "") in ("", "0")


def cache_dir() -> pathlib.Path:
    """Where the results are kept."""
    explicit = os.environ.get("SMRAC_CACHE_DIR")
    if explicit:
        return pathlib.Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (pathlib.Path(xdg) if xdg else pathlib.Path.home() / ".cache") / "smrac"


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


def sources_digest(root: pathlib.Path = _SOURCES) -> str:
    """SHA-256 of the relative path and bytes of every ``.py`` file under ``root``, in sorted order."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def key(kind: str, inputs: object, files: Iterable[pathlib.Path], *, sources: pathlib.Path = _SOURCES) -> str:
    """The digest a result of ``kind`` for ``inputs`` (reading ``files``) is kept under."""
    digest = hashlib.sha256()

    def part(label: str, data: bytes) -> None:
        digest.update(label.encode())
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)

    part("format", str(FORMAT).encode())
    part("kind", kind.encode())
    part("inputs", pickle.dumps(inputs, protocol=5))
    for path in files:
        part("file", str(path).encode())
        part("bytes", path.read_bytes())
    part("sources", sources_digest(sources).encode())
    part("python", sys.version.encode())
    for package in PACKAGES:
        part(package, _version(package).encode())
    part("platform", f"{platform.platform()}|{platform.machine()}|{platform.node()}".encode())
    env = sorted((k, v) for k, v in os.environ.items() if k.startswith(("NUMBA_", "SMRAC_")))
    part("env", repr(env).encode())
    return digest.hexdigest()


def cached(kind: str, compute: Callable[[], T], inputs: object, files: Iterable[pathlib.Path] = ()) -> T:
    """``compute()``, or the result it gave before for the same ``kind``, ``inputs``, ``files`` and code.

    An exception of ``compute`` is not cached (it propagates). A missing file in ``files`` skips the cache.
    """
    if not enabled():
        return compute()
    try:
        digest = key(kind, inputs, list(files))
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        return compute()  # an input that cannot be named exactly is never looked up
    path = cache_dir() / f"{kind}-{digest}.pickle"
    try:
        with path.open("rb") as stored:
            found: T = pickle.load(stored)
        return found
    except Exception:  # absent, unreadable or corrupt: compute it again
        pass
    result = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("wb", dir=path.parent, prefix=".tmp-", delete=False) as out:
            pickle.dump(result, out, protocol=5)
        os.replace(out.name, path)
    except OSError:
        pass  # a read-only or full disk: the result is still right, only not kept
    return result
