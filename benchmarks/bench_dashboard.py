"""Benchmark the live dashboard with one headless Chromium connected.

Usage::

    python benchmarks/bench_dashboard.py [--seconds 30] [--trials 15]

It starts the dashboard in a child process (the "server process": the loop
thread, the display thread and viser), opens it in headless Chromium
(docs/viser-notes.md) and measures, printing medians and percentiles:

1. over ``--seconds`` of steady streaming (plots at 10 Hz, scene at 30 Hz):
   sim time / wall time, overall and per 1 s window; the backlog the loop
   had to drop; the server process's CPU as a fraction of one core (utime +
   stime from /proc/<pid>/stat); and how late a bare thread in the same
   process wakes from a 1 ms sleep (the machine's own starvation, which the
   loop must recover from rather than drop);
2. over ``--trials`` mouse drags of the gizmo along +x:
   - the server's share: from the hand message reaching the loop to the first
     scene pose sent with the end-effector 0.2 mm further along +x;
   - for information, the browser's share on top: from the mouse move (just
     before Playwright dispatches it) to the server seeing the hand point,
     F_ext,x > 0.5 N and the motion. Both processes read CLOCK_MONOTONIC.

Targets: sim/wall >= 0.995 overall and >= 0.98 at the 5th percentile of the
1 s windows; CPU < 0.5 core; server share of drag-to-scene <= 40 ms at p95.
The browser-side figure cannot be judged here: WebGL renders in software.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PROBE_SLEEP = 0.001  # [s] the bare thread's sleep
sys.path.insert(0, str(ROOT))

WATCH_TIMEOUT = 2.0  # [s] a trial that sees no response within this is reported as lost
MOTION = 0.0002  # [m] end-effector travel that counts as "the arm responded" (at rest it stays within 1e-15 m)
FORCE = 0.5  # [N] F_ext,x that counts as "the force responded"
DRAG = 0.2  # [m] mouse drag along +x per trial
REST_TOLERANCE = 0.005  # [m] the arm is back at x_d between trials
VIEWPORT = (1280, 720)  # [px] a laptop-sized page; software WebGL cost grows with the pixel count


# --- the server process --------------------------------------------------------


class SleepProbe:
    """A bare thread that sleeps PROBE_SLEEP in a loop and records how late it wakes [s]."""

    def __init__(self) -> None:
        import collections
        import threading

        self.late: collections.deque[float] = collections.deque(maxlen=200_000)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sleep-probe", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            t0 = time.perf_counter()
            time.sleep(PROBE_SLEEP)
            self.late.append(time.perf_counter() - t0 - PROBE_SLEEP)

    def take(self) -> list[float]:
        values = list(self.late)
        self.late.clear()
        return values

    def stop(self) -> None:
        self._stop.set()


def serve(port: int, max_catchup: float | None) -> None:
    """Run the dashboard and answer JSON commands on stdin, one per line."""
    import smrac.realtime

    if max_catchup is not None:  # to measure the loop as it was before catch-up was sized to a step
        smrac.realtime.MAX_CATCHUP = max_catchup
    from app.dashboard import Dashboard
    from smrac.config import SimConfig
    from smrac.realtime import RealtimeLoop
    from smrac.urdf import DEFAULT_URDF

    loop = RealtimeLoop(SimConfig(), scenario="drag")
    dash = Dashboard(loop, DEFAULT_URDF, port=port)
    loop.start()
    dash.start()
    probe = SleepProbe()

    def reply(**fields: Any) -> None:
        print(json.dumps(fields), flush=True)

    reply(ready=dash.port)
    for line in sys.stdin:
        command = json.loads(line)
        op = command["op"]
        if op == "status":
            snap = loop.snapshot()
            reply(now=time.monotonic(), t=snap.t, ee=snap.ee.tolist(), hand=snap.hand is not None,
                  frames=dash.frames, plots=dash.plots.updates, clients=len(dash.server.get_clients()),
                  dropped=snap.dropped, behind=snap.behind)
        elif op == "probe":
            reply(late=probe.take())
        elif op == "watch":
            # Armed: poll the snapshot until hand, force and motion have all responded,
            # and the display thread has sent a scene pose that shows the motion.
            x0 = float(loop.snapshot().ee[0])
            hands_before = len(dash.hand_events)
            reply(armed=True)
            seen: dict[str, float] = {}
            deadline = time.monotonic() + WATCH_TIMEOUT
            while len(seen) < 5 and time.monotonic() < deadline:
                events = list(dash.hand_events)[hands_before:]
                grabbed = [t for t, point in events if point is not None]
                if "hand_arrived" not in seen and grabbed:
                    seen["hand_arrived"] = grabbed[0]
                if "hand_arrived" in seen and "scene" not in seen:
                    shown = [t for t, x, _ in list(dash.published)
                             if t > seen["hand_arrived"] and x > x0 + MOTION]
                    if shown:
                        seen["scene"] = shown[0]
                snap = loop.snapshot()
                now = time.monotonic()
                if "hand" not in seen and snap.hand is not None:
                    seen["hand"] = now
                if "force" not in seen and snap.force[0] > FORCE:
                    seen["force"] = now
                if "motion" not in seen and snap.ee[0] > x0 + MOTION:
                    seen["motion"] = now
                time.sleep(0.0005)
            reply(**seen)
        elif op == "quit":
            break
    probe.stop()
    dash.stop()
    loop.stop()


# --- the measuring process -----------------------------------------------------


class Child:
    def __init__(self, port: int, max_catchup: float | None) -> None:
        extra = [] if max_catchup is None else ["--max-catchup", str(max_catchup)]
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "--serve", "--port", str(port), *extra],
            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1,
        )
        self.port = int(self._read("ready"))

    def _read(self, key: str | None = None) -> Any:
        assert self.proc.stdout is not None
        while True:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError("the dashboard process exited")
            if line.startswith("{"):
                data = json.loads(line)
                return data[key] if key else data

    def ask(self, op: str) -> dict[str, Any]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"op": op}) + "\n")
        self.proc.stdin.flush()
        return self._read()  # type: ignore[no-any-return]

    def cpu_seconds(self) -> float:
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        utime, stime = int(fields[11]), int(fields[12])  # fields 14, 15 of proc(5)
        return (utime + stime) / os.sysconf("SC_CLK_TCK")

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
        return float("nan")

    def close(self) -> None:
        with contextlib.suppress(RuntimeError, BrokenPipeError):
            self.ask("quit")
        self.proc.wait(timeout=20)


def steady(child: Child, seconds: float) -> dict[str, list[float]]:
    """Per-second RTF and CPU over ``seconds`` of streaming, the dropped backlog, and the probe."""
    rtf, cpu = [], []
    rss0 = child.rss_mb()
    child.ask("probe")  # start the probe's record now
    first = child.ask("status")
    prev, prev_cpu = first, child.cpu_seconds()
    for _ in range(int(seconds)):
        time.sleep(1.0)
        now, now_cpu = child.ask("status"), child.cpu_seconds()
        wall = now["now"] - prev["now"]
        rtf.append((now["t"] - prev["t"]) / wall)
        cpu.append((now_cpu - prev_cpu) / wall)
        prev, prev_cpu = now, now_cpu
    last = prev
    wall = last["now"] - first["now"]
    return {
        "rtf": rtf,
        "rtf_overall": [(last["t"] - first["t"]) / wall],
        "dropped_s": [last["dropped"] - first["dropped"]],
        "cpu": cpu,
        "frames_hz": [(last["frames"] - first["frames"]) / wall],
        "plots_hz": [(last["plots"] - first["plots"]) / wall],
        "rss_mb": [rss0, child.rss_mb()],
        "probe_late": child.ask("probe")["late"],
    }


def drag_trials(child: Child, page: Any, trials: int) -> dict[str, list[float]]:
    from app._gizmo import GIZMO_SCALE
    from tests.support.dashboard import ARROW_GRIP, gizmo_point, poll

    keys = ("hand", "force", "motion", "hand_arrived", "scene")
    latency: dict[str, list[float]] = {"hand": [], "force": [], "motion": [], "server": []}
    lost = 0
    for _ in range(trials):
        # Start at rest, released, with the gizmo back on the end-effector.
        poll(lambda: (s := child.ask("status")) and not s["hand"]
             and abs(s["ee"][0]) < REST_TOLERANCE and abs(s["ee"][1] - 0.3) < REST_TOLERANCE, 30.0, 0.1)
        time.sleep(0.2)  # let the display thread put the gizmo on the arm
        grip = ARROW_GRIP * GIZMO_SCALE
        start, end = gizmo_point(page, grip), gizmo_point(page, grip + DRAG)
        page.mouse.move(*start)
        page.mouse.down()
        assert child.ask("watch")["armed"]
        t0 = time.monotonic()
        page.mouse.move(*end, steps=1)
        seen = child._read()
        page.mouse.up()
        if set(seen) != set(keys):
            lost += 1
            continue
        for key in ("hand", "force", "motion"):
            latency[key].append(seen[key] - t0)
        latency["server"].append(seen["scene"] - seen["hand_arrived"])
    latency["lost"] = [float(lost)]
    return latency


@contextlib.contextmanager
def busy_load(processes: int) -> Any:
    """``processes`` busy-looping children for the duration of the block."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(processes)]
    try:
        yield
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def percentile(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, max(0, round(q / 100.0 * (len(v) - 1))))] if v else float("nan")


def describe(name: str, values: list[float], unit: str, scale: float = 1.0) -> str:
    if not values:
        return f"{name:<34} no samples"
    v = sorted(x * scale for x in values)
    return (f"{name:<34} median {statistics.median(v):8.3f} {unit}   "
            f"min {v[0]:8.3f}   max {v[-1]:8.3f}   (n = {len(v)})")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--trials", type=int, default=15)
    parser.add_argument("--load", type=int, default=0,
                        help="busy processes to start during the streaming phase (a starved machine)")
    parser.add_argument("--max-catchup", type=float, default=None,
                        help="override the loop's catch-up limit [s] (0.05 was the old value)")
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        serve(args.port, args.max_catchup)
        return 0

    from playwright.sync_api import sync_playwright

    from tests.support.dashboard import chromium, free_port, poll, wait_for_scene

    child = Child(free_port(), args.max_catchup)
    try:
        with sync_playwright() as playwright, chromium(playwright, width=VIEWPORT[0], height=VIEWPORT[1]) as context:
            page = context.new_page()
            page.goto(f"http://127.0.0.1:{child.port}")
            wait_for_scene(page, 90.0)
            poll(lambda: child.ask("status")["clients"] == 1, 30.0, 0.1)
            time.sleep(2.0)  # past the page's start-up burst
            with busy_load(args.load):
                s = steady(child, args.seconds)
            d = drag_trials(child, page, args.trials)
    finally:
        child.close()

    print(f"dashboard benchmark: one headless Chromium, {args.seconds:.0f} s streaming, {args.trials} drags, "
          f"{args.load} busy processes, catch-up {'default' if args.max_catchup is None else args.max_catchup} s")
    print(describe("sim time / wall time (per 1 s)", s["rtf"], ""))
    print(f"{'':<34} overall {s['rtf_overall'][0]:.4f} (target >= 0.995); "
          f"5th percentile {percentile(s['rtf'], 5):.4f} (target >= 0.98)")
    print(f"{'backlog dropped by the loop':<34} {s['dropped_s'][0] * 1e3:.1f} ms in all")
    late = [x * 1e3 for x in s["probe_late"]]
    print(f"{'bare thread, 1 ms sleep: late by':<34} median {statistics.median(late):.3f} ms   "
          f"p99 {percentile(late, 99):.2f} ms   max {max(late):.1f} ms   "
          f"> 50 ms: {sum(x > 50 for x in late)} of {len(late)}")
    print(describe("server CPU, fraction of one core", s["cpu"], "core"))
    print(f"{'':<34} overall {statistics.fmean(s['cpu']):.3f} core (target < 0.5)")
    print(f"{'display frames, plot updates':<34} {s['frames_hz'][0]:.1f} Hz, {s['plots_hz'][0]:.1f} Hz")
    print(f"{'server RSS, start -> end':<34} {s['rss_mb'][0]:.0f} MB -> {s['rss_mb'][1]:.0f} MB")
    print(describe("hand at loop -> scene shows motion", d["server"], "ms", 1e3))
    print(f"{'':<34} p95 {percentile(d['server'], 95) * 1e3:.1f} ms (target <= 40 ms: the server's share)")
    print(describe("mouse move -> hand at server", d["hand"], "ms", 1e3))
    print(describe("mouse move -> F_ext,x > 0.5 N", d["force"], "ms", 1e3))
    print(describe("mouse move -> ee moved 0.2 mm (+x)", d["motion"], "ms", 1e3))
    print(f"{'':<34} browser-side figures are information only (software WebGL); "
          f"trials without a response: {int(d['lost'][0])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
