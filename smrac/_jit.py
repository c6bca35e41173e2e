"""One place that says how smrac compiles its hot math.

Every kernel is compiled by numba in nopython mode and cached on disk next to
the source, so that only the very first run pays the compile cost.

numba itself is not imported until a kernel is first called: importing it and
readying it for the first kernel (even one loaded from the cache) takes about a
second, more than a command that calls no kernel (``smrac --help``, ``smrac run
--duration 0``) needs in all. Until then :func:`kernel` and :func:`inline_kernel` return a
:class:`LazyKernel`, which records the function and its options. The first call
of any of them imports numba, makes the numba dispatcher of every kernel defined
so far (exactly ``numba.njit(cache=True, nogil=True, ...)(fn)``, as an eager
decorator would have: the compiled code and its cache are the same), and puts
each dispatcher in place of its wrapper in the namespace of every loaded module
(the kernel's own, and any that imported it by name), so that compiled code that
calls a kernel sees the dispatcher itself, and numba inlines and links it as it
always did. A kernel defined after that is decorated at once. A wrapper that
numba meets elsewhere (kept in a container, or captured before the swap) still
types as its dispatcher (``_numba_type_``) and exposes its ``targetoptions`` and
``py_func``, which is all numba's inliner reads.

numba keys a cached kernel on its own file only: a kernel that calls kernels
from another file would keep running their old code after that file is edited.
So the cache is stamped with a digest of every smrac source file (subpackages too), and cleared
when the digest changes (:func:`_drop_stale_cache`, run once, before numba's
first load from the cache).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import hashlib
import importlib
import os
import pathlib
import sys
import threading
import time
import types
from collections.abc import Callable
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = pathlib.Path(__file__).resolve().parent
_CACHE = _PACKAGE / "__pycache__"
_STAMP = _CACHE / "numba-sources.sha256"
_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True}

_numba: Any = None  # the numba module, once a kernel has been called
_pending: list[LazyKernel] = []  # kernels defined before that, not yet handed to numba
_lock = threading.RLock()


def _drop_stale_cache() -> None:
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(path.relative_to(_PACKAGE).as_posix().encode())
        digest.update(path.read_bytes())
    stamp = digest.hexdigest()
    try:
        if _STAMP.is_file() and _STAMP.read_text(encoding="ascii") == stamp:
            return
        for stale in [*_PACKAGE.rglob("__pycache__/*.nbi"), *_PACKAGE.rglob("__pycache__/*.nbc")]:
            stale.unlink(missing_ok=True)
        _CACHE.mkdir(exist_ok=True)
        _STAMP.write_text(stamp, encoding="ascii")
    except OSError:
        pass  # a read-only install: numba then caches elsewhere, or not at all


def load_numba() -> Any:
    """Import numba and hand it every kernel defined so far; the numba module. Idempotent, thread-safe."""
    global _numba
    if _numba is not None:
        return _numba
    with _lock:
        if _numba is None:
            _drop_stale_cache()
            import numba

            _lock_cache_saves()
            _lock_compiles()

            for lazy in _pending:
                lazy._dispatcher = numba.njit(**lazy._options)(lazy.py_func)
            _pending.clear()
            _swap_in_modules()
            _numba = numba  # last: a thread that sees it set finds every dispatcher in place
    return _numba


def _lock_cache_saves() -> None:
    """Make each save to numba's disk cache hold an exclusive lock on a file beside the cache's index.

    numba saves an entry by reading its index, numbering the new entry after those it found, and writing
    both back, with no lock (``numba.core.caching.IndexDataCacheFile.save``). Two processes that compile
    the same kernel at once (the dashboard and its helper, :mod:`smrac.warmup`) can both number theirs 1:
    one entry is then lost, or worse, the index keeps one process's signature and the data file the other's
    code, which a later run would load and run on the wrong types. Under the lock the second save sees
    the first. Without ``fcntl`` (Windows) nothing changes.
    """
    try:
        import fcntl
    except ImportError:
        return
    from numba.core import caching

    original = caching.IndexDataCacheFile.save
    if getattr(original, "_smrac_locked", False):
        return

    def save(self: Any, key: Any, data: Any) -> None:
        try:
            fd = os.open(self._index_path + ".lock", os.O_CREAT | os.O_RDWR, 0o644)
        except OSError:  # an unwritable cache: numba's own save fails the same way and says so
            return original(self, key, data)
        try:
            with contextlib.suppress(OSError):  # a file system without flock (some network mounts): unlocked
                fcntl.flock(fd, fcntl.LOCK_EX)
            return original(self, key, data)
        finally:
            os.close(fd)  # and with it the lock

    save._smrac_locked = True  # type: ignore[attr-defined]
    caching.IndexDataCacheFile.save = save  # type: ignore[method-assign]


#: [s] how long a compile waits for another process compiling the same specialisation before it compiles
#: its own copy (a Panda family takes ~90 s on a busy 2-core machine; a process that dies frees its lock).
COMPILE_LOCK_WAIT = 300.0
_held: set[str] = set()  # the compile locks this process holds (its compiles run one at a time, as numba's)


def _lock_compiles() -> None:
    """Make a compile of a cached kernel wait while another process compiles the same specialisation, and
    then load that one's result from the disk cache instead of compiling it again.

    Two processes that need the same kernel on a cold cache (the dashboard and a ``smrac run``, the
    workers of a sweep, two test workers) each compiled it, for up to a minute each. The lock is an
    ``fcntl`` lock on a file beside the kernel's cache index, one per signature, taken under numba's own
    compiler lock (so one thread of a process waits at a time, as it would for numba) and held over
    numba's compile, whose first step is the look-up in the disk cache. A callee's compile takes its own
    lock inside the caller's: the locks follow the call graph, which has no cycle, and a wait longer than
    :data:`COMPILE_LOCK_WAIT` compiles anyway. Without ``fcntl`` (Windows) nothing changes.
    """
    try:
        import fcntl
    except ImportError:
        return
    from numba.core import sigutils
    from numba.core.compiler_lock import global_compiler_lock
    from numba.core.dispatcher import Dispatcher

    original = Dispatcher.compile
    if getattr(original, "_smrac_locked", False):
        return

    def compile(self: Any, sig: Any) -> Any:
        index = getattr(getattr(self._cache, "_cache_file", None), "_index_path", None)
        if index is None:
            return original(self, sig)
        args, _ = sigutils.normalize_signature(sig)
        if tuple(args) in self.overloads or _in_disk_cache(self, sig):
            return original(self, sig)  # nothing to compile: a load, which needs no lock
        key = hashlib.sha1(repr(tuple(args)).encode()).hexdigest()[:16]
        path = f"{index}.{key}.lock"
        with global_compiler_lock:
            if path in _held:  # this very compile, re-entered
                return original(self, sig)
            try:
                fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
            except OSError:  # an unwritable cache: compile as numba would
                return original(self, sig)
            try:
                deadline = time.monotonic() + COMPILE_LOCK_WAIT
                while True:
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                        break
                    except OSError as exc:
                        if exc.errno not in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES):
                            break  # a file system without flock (some network mounts): compile unlocked
                        if time.monotonic() > deadline:
                            break  # compile our own copy; the save lock keeps the index whole
                        time.sleep(0.02)
                _held.add(path)
                try:
                    return original(self, sig)
                finally:
                    _held.discard(path)
            finally:
                os.close(fd)  # and with it the lock

    compile._smrac_locked = True  # type: ignore[attr-defined]
    Dispatcher.compile = compile  # type: ignore[method-assign]


def _in_disk_cache(dispatcher: Any, sig: Any) -> bool:
    """Whether numba's disk cache holds ``sig`` of ``dispatcher`` now (its own index look-up, without the
    load): processes that only load, a sweep's workers on a warm cache, do not wait for each other."""
    try:
        cache = dispatcher._cache
        return cache._index_key(sig, dispatcher.targetctx.codegen()) in cache._cache_file._load_index()
    except Exception:  # numba's internals moved, or an unreadable index: take the lock and let numba look
        return False


def _swap_in_modules() -> None:
    """Put each dispatcher in place of its wrapper in every loaded module's namespace."""
    for module in list(sys.modules.values()):
        if not isinstance(module, types.ModuleType):
            continue
        namespace = vars(module)
        for name, value in list(namespace.items()):
            if type(value) is LazyKernel:
                namespace[name] = value._dispatcher


class LazyKernel:
    """A kernel whose numba dispatcher is made on first use (:func:`load_numba`); calls go to it."""

    def __init__(self, fn: Callable[..., Any], options: dict[str, Any]) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self._options = options
        self._dispatcher: Any = None

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher (importing numba on first use)."""
        if self._dispatcher is None:
            load_numba()
        return self._dispatcher

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.dispatcher(*args, **kwargs)

    @property
    def _numba_type_(self) -> Any:  # what numba's typeof() asks of an object it does not know
        return load_numba().types.Dispatcher(self.dispatcher)

    def __getattr__(self, name: str) -> Any:  # the dispatcher's own API: targetoptions, signatures, ...
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __reduce__(self) -> tuple[Callable[[str, str], Any], tuple[str, str]]:
        return _by_name, (self.__module__, self.__qualname__)

    def __repr__(self) -> str:
        return f"<smrac kernel {self.__module__}.{self.__qualname__}>"


def _by_name(module: str, qualname: str) -> Any:
    target: Any = importlib.import_module(module)
    for part in qualname.split("."):
        target = getattr(target, part)
    return target


def _decorate(fn: Callable[..., Any], options: dict[str, Any]) -> Any:
    with _lock:
        if _numba is not None:
            return _numba.njit(**options)(fn)
        lazy = LazyKernel(fn, options)
        _pending.append(lazy)
        return lazy


def kernel(fn: F) -> F:
    """Compile ``fn`` as a cached, nopython numba kernel (no fastmath: results stay IEEE)."""
    return cast(F, _decorate(fn, dict(_OPTIONS)))


def inline_kernel(fn: F) -> F:
    """:func:`kernel`, inlined into its callers by numba.

    For the small functions of the step's inner loop that take the Model: called
    without inlining, each call copies the whole Model struct (its arrays included),
    which cost ~1 µs per step once the Model had grown to the controllers' fields.
    Only for small ones: numba's inliner copies the callee's IR at every call site, and
    inlining the admittance's RK4 (16 stages' worth) and the whole step into the loop took
    most of a first compile (37 s of a family's 40 s). Those are kernels of their own: the
    step (one call per step, its Model copied once) and the RK4 on a few numbers
    (:func:`smrac.mrac.rk4`), which LLVM inlines as it sees fit.
    """
    return cast(F, _decorate(fn, {**_OPTIONS, "inline": "always"}))


def load_cached(fn: Any, *args: Any) -> bool:
    """Whether kernel ``fn`` is compiled for the types of ``args`` in this process, or in numba's disk cache
    (then loaded, as a call would load it); never compiles.

    What numba's dispatcher does before it compiles (``Dispatcher.compile``), without the compile. It reads
    numba internals; if they have changed, the answer is False, which costs a caller a compile it did not
    need, never a wrong result.
    """
    load_numba()
    dispatcher = fn.dispatcher if isinstance(fn, LazyKernel) else fn
    try:
        from numba.core.compiler_lock import global_compiler_lock

        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        with global_compiler_lock:
            if dispatcher.overloads.get(sig) is not None:
                return True
            cres = dispatcher._cache.load_overload(sig, dispatcher.targetctx)
            if cres is None:
                return False
            dispatcher.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
            dispatcher.add_overload(cres)
            return True
    except Exception:  # numba's internals moved: say "not compiled"
        return False
