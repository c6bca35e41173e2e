"""An on-disk cache of a pure command's result, keyed by everything the result depends on.

``smrac certify`` spends about 2 s on each call (numba's import and readiness, cvxpy's import and
solve, 24 000 sampled plant steps) to print the same verdict for the same inputs. :func:`cached` keeps
the result in ``$SMRAC_CACHE_DIR`` (else ``$XDG_CACHE_HOME/smrac``, else ``~/.cache/smrac``), under a
SHA-256 digest of:

- the kind of result and a version of this file's format (:data:`FORMAT`);
- the inputs, pickled (a frozen ``SimConfig`` pickles every field; a different value gives other bytes,
  so a change of any field misses; the digest only dumps, nothing is ever unpickled);
- the bytes of every file the result reads (the URDF);
- the bytes and relative path of every ``.py`` file of the ``smrac`` package (any change of the code
  misses, whatever it touches);
- the versions of Python and of every package the figures go through (numpy, scipy, numba, llvmlite,
  cvxpy and its solvers), the platform and the host name (numba compiles for this CPU);
- every ``NUMBA_*`` and ``SMRAC_*`` environment variable.

It can return a stale verdict only if something outside this list changes the result, which is why the
list is the inputs of a pure function: the certificate reads nothing else (no clock, no randomness that is
not seeded from the inputs). ``SMRAC_NO_RESULT_CACHE=1`` turns it off (the test suite does, because tests
monkeypatch the library in-process, which no digest sees).

The cache is never the source of a verdict it cannot check. An entry is JSON, never a pickle: its kind, its
key and a description of its inputs (``repr``) are stored beside the result and compared on load, so that an
entry copied under another key, or made for other inputs, is not believed. Only a regular file of at most
:data:`MAX_BYTES` is read, opened without following a link and without blocking (a FIFO at a key is refused,
not waited on). The caller's ``decode`` rebuilds the result from plain data (a wrong shape raises), and its
``check`` re-verifies what is cheap to (a stored Lyapunov matrix against the models' LMIs). An entry that
fails any of these is computed again and overwritten, with one line on stderr saying so; an absent entry is
computed silently; a cache that cannot be written is skipped silently. A miss returns its result as a hit
would (encoded and decoded), so that both print the same.
"""

from __future__ import annotations

import errno
import hashlib
import importlib.metadata
import json
import os
import pathlib
import pickle
import platform
import stat
import sys
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from smrac.files import write_atomically

T = TypeVar("T")

FORMAT = 2  # bump when what is stored changes shape (1: pickles, never read again)
MAX_BYTES = 4 * 2**20  # a certify entry is about 10 kB: anything near this is not one of ours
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


class _RefusedError(Exception):
    """An entry that is there but is not believed; the message says why (after the entry's path)."""


def _identity(value: Any) -> Any:
    return value


def _plain(value: Any) -> Any:
    """numpy's scalars and arrays as JSON's numbers and lists (``json.dumps``'s ``default``)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not data")


def _read_regular(path: pathlib.Path) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most :data:`MAX_BYTES` (FileNotFoundError if absent,
    _RefusedError otherwise), opened without following a link and without blocking."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise _RefusedError(f"cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):  # a FIFO would block the open, a device could act on it: not even opened
        raise _RefusedError("is not a regular file")
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise
    except OSError as exc:  # ELOOP: replaced by a link since the lstat
        reason = "is a symbolic link" if exc.errno == errno.ELOOP else f"cannot be read ({exc.strerror or exc})"
        raise _RefusedError(reason) from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # replaced since the lstat
            raise _RefusedError("is not a regular file")
        chunks: list[bytes] = []
        size = 0
        while size <= MAX_BYTES:
            chunk = os.read(fd, MAX_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise _RefusedError(f"cannot be read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if size > MAX_BYTES:
        raise _RefusedError(f"is larger than {MAX_BYTES} bytes")
    return b"".join(chunks)


def _load(path: pathlib.Path, header: dict[str, Any], decode: Callable[[Any], T],
          check: Callable[[T], str | None] | None) -> T:
    """The result stored at ``path`` if its entry holds ``header`` and its result decodes and checks."""
    try:
        entry = json.loads(_read_regular(path).decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise _RefusedError("is not JSON") from None
    if not isinstance(entry, dict) or "result" not in entry:
        raise _RefusedError("is not a result cache entry")
    for field in ("format", "kind", "key"):
        if entry.get(field) != header[field]:
            raise _RefusedError("did not match its key")
    if entry.get("inputs") != header["inputs"]:
        raise _RefusedError("was made for other inputs")
    try:
        found = decode(entry["result"])
    except Exception:  # any shape the decoder does not expect: the message is all that is needed
        raise _RefusedError("has a result of the wrong shape") from None
    failed = check(found) if check is not None else None
    if failed is not None:
        raise _RefusedError(failed)
    return found


def cached(kind: str, compute: Callable[[], T], inputs: object, files: Iterable[pathlib.Path] = (), *,
           encode: Callable[[T], Any] = _identity, decode: Callable[[Any], T] = _identity,
           check: Callable[[T], str | None] | None = None) -> T:
    """``compute()``, or the result it gave before for the same ``kind``, ``inputs``, ``files`` and code.

    ``encode`` makes the result plain data (dicts, lists, str, numbers, bool, None; numpy's arrays and
    scalars are turned into lists and numbers); ``decode`` rebuilds it, raising on any other shape; ``check``
    re-verifies a decoded result, returning why it is refused or None. A stored entry that fails any of them
    is computed again (one line on stderr). An exception of ``compute`` is not cached (it propagates). A
    missing file in ``files`` skips the cache.
    """
    if not enabled():
        return compute()
    try:
        digest = key(kind, inputs, list(files))
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        return compute()  # an input that cannot be named exactly is never looked up
    header = {"format": FORMAT, "kind": kind, "key": digest, "inputs": repr(inputs)}
    path = cache_dir() / f"{kind}-{digest}.json"
    try:
        return _load(path, header, decode, check)
    except FileNotFoundError:
        pass
    except _RefusedError as exc:
        print(f"smrac: result cache entry {path} {exc}; computed again", file=sys.stderr, flush=True)
    result = compute()
    try:
        text = json.dumps({**header, "result": encode(result)}, default=_plain)
        stored = decode(json.loads(text)["result"])  # what a hit will return, so that both print the same
    except Exception:  # not data this encoder and decoder can keep: the result is right, only not kept
        return result
    if len(text.encode()) > MAX_BYTES:
        return stored
    _store(path, text)
    return stored


def _store(path: pathlib.Path, text: str) -> None:
    """Write ``text`` beside ``path`` and rename it into place; skipped silently if it cannot be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), mode=0o600)  # the user's own
    except OSError:  # a read-only or full disk: the result is still right, only not kept
        pass
