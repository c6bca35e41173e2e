"""How long the dashboard takes from launch to an answering page and to a running loop.

Usage::

    python benchmarks/bench_dashboard_start.py [--cold] [--arm panda] [--burn 2]

Launches ``python -m app`` from this checkout on a free port and times, from the launch: the first
HTTP answer of the page, and the terminal's ``the loop runs`` line (printed once the controller is
compiled; a warm start prints nothing, and is timed to the page alone). ``--cold`` gives it an empty
numba cache of its own (``NUMBA_CACHE_DIR`` in a temporary directory, the helper process inherits
it), which is a machine's first run without touching this checkout's cache. ``--burn N`` runs N
CPU-burning processes beside it (the machine "at load N"). Prints the figures and the load average.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def measure(cold: bool, arm: str | None, timeout: float = 600.0) -> tuple[float | None, float | None, list[str]]:
    """(seconds to the page's first answer, seconds to the loop's start or None, the terminal's lines)."""
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with tempfile.TemporaryDirectory() as cache:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache
        args = [sys.executable, "-m", "app", "--port", str(port)] + (["--arm", arm] if arm else [])
        t0 = time.perf_counter()
        proc = subprocess.Popen(args, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines: list[tuple[float, str]] = []

        def read(stream: object) -> None:
            for line in stream:  # type: ignore[attr-defined]
                lines.append((time.perf_counter() - t0, line.rstrip()))

        for stream in (proc.stdout, proc.stderr):
            threading.Thread(target=read, args=(stream,), daemon=True).start()
        page = loop = None
        try:
            while time.perf_counter() - t0 < timeout and proc.poll() is None:
                now = time.perf_counter() - t0
                if page is None:
                    try:
                        urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=1).read()
                        page = time.perf_counter() - t0
                    except OSError:
                        pass
                runs = [t for t, line in lines if "the loop runs" in line]
                if runs:
                    loop = runs[0]
                    break
                compiling = any("compiling the controller" in line for _, line in lines)
                if page is not None and not compiling and now > page + 3.0:
                    break  # warm: nothing to compile, nothing said
                time.sleep(0.05)
        finally:
            proc.terminate()
            proc.wait(30)
    return page, loop, [f"{t:6.1f} s  {line}" for t, line in lines if "│" not in line and "╭" not in line
                        and "╰" not in line]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cold", action="store_true", help="an empty numba cache of its own")
    parser.add_argument("--arm", default=None, help="a named arm (two_link, three_link, panda)")
    parser.add_argument("--burn", type=int, default=0, help="CPU-burning processes beside it")
    args = parser.parse_args()
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.burn)]
    try:
        if burners:
            time.sleep(5.0)
        page, loop, lines = measure(args.cold, args.arm)
    finally:
        for b in burners:
            b.kill()
    load = os.getloadavg()
    print(f"dashboard start ({'cold' if args.cold else 'warm'} numba cache, arm {args.arm or 'two_link'}, "
          f"{args.burn} CPU burners, load average {load[0]:.2f} {load[1]:.2f}):")
    print(f"  page answered after {page:.1f} s" if page is not None else "  the page never answered")
    print(f"  loop runs after {loop:.1f} s" if loop is not None else "  no compile reported (a warm cache)")
    for line in lines:
        print("   ", line)
    return 0 if page is not None else 1


if __name__ == "__main__":
    sys.exit(main())
