"""numba's disk cache under processes that compile the same kernel at once (smrac._jit._lock_cache_saves).

Each child compiles its own specialisation of one kernel, and numba's save in it waits, after reading
the index and before writing it back, until every child has got that far (the window in which, unlocked,
two saves number their entries alike) or, locked, until the others could not. A fresh process must then
find every specialisation in the index and run each one's own code.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import textwrap
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

KERNEL = textwrap.dedent("""
    from smrac._jit import kernel

    @kernel
    def twice_plus(x, y):
        return x + x + y
""")

#: Each child's arguments, and what twice_plus returns for them (each a signature of its own)
CASES = {"int": ("3", "1", "7"), "float": ("1.5", "0.25", "3.25"), "complex": ("1j", "2", "(2+2j)"),
         "bool-int": ("True", "5", "7")}

CHILD = textwrap.dedent("""
    import pathlib, sys, time
    sys.path.insert(0, sys.argv[1])
    from smrac import _jit
    _jit.load_numba()
    from numba.core import caching
    write = caching.IndexDataCacheFile._save_index
    here = pathlib.Path.cwd()
    def save_index_when_told(self, overloads):  # numba has read the index: say so, wait for the others
        (here / ("ready-" + sys.argv[4])).touch()
        while not (here / "go").exists():
            time.sleep(0.01)
        write(self, overloads)
    caching.IndexDataCacheFile._save_index = save_index_when_told
    import kmod
    (here / ("imported-" + sys.argv[4])).touch()
    while not (here / "start").exists():  # every child has imported numba: only the saves are left to race
        time.sleep(0.01)
    print(kmod.twice_plus(eval(sys.argv[2]), eval(sys.argv[3])))
""")

#: [s] how long after the first child is ready the others may take to be ready too: unlocked, they all
#: are (each read the index and waits); locked, the rest wait for the lock, not at the marker
READY_WINDOW = 5.0


def _run(code: str, *args: str, cwd: pathlib.Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(cwd), str(ROOT)])}
    env.pop("NUMBA_CACHE_DIR", None)
    return subprocess.Popen([sys.executable, "-c", code, str(ROOT), *args], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="the lock is fcntl's")
def test_saves_at_the_same_moment_keep_every_specialisation_and_its_own_code(tmp_path: pathlib.Path) -> None:
    (tmp_path / "kmod.py").write_text(KERNEL)
    children = {name: _run(CHILD, x, y, name, cwd=tmp_path) for name, (x, y, _) in CASES.items()}
    started = time.monotonic()
    while len(list(tmp_path.glob("imported-*"))) < len(CASES):
        assert all(child.poll() is None for child in children.values()), "a child ended before compiling"
        assert time.monotonic() - started < 300, "the children did not import numba within 300 s"
        time.sleep(0.01)
    (tmp_path / "start").touch()
    deadline = None
    while True:
        ready = len(list(tmp_path.glob("ready-*")))
        if ready == len(CASES) or (deadline is not None and time.monotonic() > deadline):
            break
        if ready and deadline is None:
            deadline = time.monotonic() + READY_WINDOW
        assert all(child.poll() is None for child in children.values()), "a child ended before saving"
        time.sleep(0.01)
    (tmp_path / "go").touch()
    for name, child in children.items():
        out, err = child.communicate(timeout=300)
        assert child.returncode == 0, err
        assert out.strip() == CASES[name][2]
    index = sorted((tmp_path / "__pycache__").glob("kmod.twice_plus-*.nbi"))
    assert len(index) == 1
    data = sorted((tmp_path / "__pycache__").glob("kmod.twice_plus-*.nbc"))
    assert len(data) == len(CASES), [d.name for d in data]
    check = textwrap.dedent("""
        import sys
        sys.path.insert(0, sys.argv[1])
        import kmod
        for x, y in [(3, 1), (1.5, 0.25), (1j, 2), (True, 5)]:
            print(kmod.twice_plus(x, y))
        d = kmod.twice_plus if hasattr(kmod.twice_plus, "stats") else kmod.twice_plus.dispatcher
        print(sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values()))
    """)
    fresh = _run(check, cwd=tmp_path)
    out, err = fresh.communicate(timeout=300)
    assert fresh.returncode == 0, err
    lines = out.split()
    assert lines[:4] == [expected for _, _, expected in CASES.values()]
    assert lines[4:] == [str(len(CASES)), "0"]  # all four from the cache, none compiled again


SAME = textwrap.dedent("""
    import pathlib, sys, time
    sys.path.insert(0, sys.argv[1])
    from smrac import _jit
    _jit.load_numba()
    from numba.core import dispatcher
    compile_types = dispatcher._FunctionCompiler.compile
    def slow(self, args, return_type):  # a compile that takes a second, so that the two overlap unlocked
        time.sleep(1.0)
        return compile_types(self, args, return_type)
    dispatcher._FunctionCompiler.compile = slow
    import kmod
    here = pathlib.Path.cwd()
    (here / ("imported-" + sys.argv[2])).touch()
    while not (here / "start").exists():
        time.sleep(0.005)
    print(kmod.twice_plus(3, 1), sum(kmod.twice_plus.stats.cache_misses.values()))
""")


@pytest.mark.skipif(sys.platform == "win32", reason="the lock is fcntl's")
def test_two_processes_compiling_the_same_kernel_compile_it_once(tmp_path: pathlib.Path) -> None:
    """Two processes call one kernel with the same types at the same moment on an empty cache: one compiles
    it, the other waits for that compile and loads it from the cache (smrac._jit._lock_compiles)."""
    (tmp_path / "kmod.py").write_text(KERNEL)
    children = [_run(SAME, name, cwd=tmp_path) for name in ("a", "b")]
    started = time.monotonic()
    while len(list(tmp_path.glob("imported-*"))) < len(children):
        assert all(child.poll() is None for child in children), "a child ended before compiling"
        assert time.monotonic() - started < 300, "the children did not import numba within 300 s"
        time.sleep(0.01)
    (tmp_path / "start").touch()
    outs = []
    for child in children:
        out, err = child.communicate(timeout=300)
        assert child.returncode == 0, err
        outs.append(out.split())
    assert [value for value, _ in outs] == ["7", "7"]
    assert sorted(misses for _, misses in outs) == ["0", "1"]  # one compile; the other a load


def test_a_kernel_in_the_disk_cache_is_loaded_without_the_compile_lock(tmp_path: pathlib.Path) -> None:
    """smrac._jit._in_disk_cache, the look-up that lets processes which only load skip the lock: False
    before the first compile, True after it, in another process too."""
    (tmp_path / "kmod.py").write_text(KERNEL)
    probe = textwrap.dedent("""
        import sys
        sys.path.insert(0, sys.argv[1])
        from smrac import _jit
        _jit.load_numba()
        from numba import int64
        import kmod
        d = kmod.twice_plus if hasattr(kmod.twice_plus, "stats") else kmod.twice_plus.dispatcher
        before = _jit._in_disk_cache(d, (int64, int64))
        d(3, 1)
        print(before, _jit._in_disk_cache(d, (int64, int64)))
    """)
    outs = []
    for _ in range(2):
        child = _run(probe, cwd=tmp_path)
        out, err = child.communicate(timeout=300)
        assert child.returncode == 0, err
        outs.append(out.split())
    assert outs == [["False", "True"], ["True", "True"]]
