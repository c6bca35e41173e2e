"""The controller object's latency per call (smrac.realtime_controller.Controller.update), beside a CPU burner:
``smrac bench --controller-object`` (smrac.bench.bench_controller_object), under the flags it had here.

Usage::

    python -m benchmarks.bench_controller [--calls 1000000] [--burners 1] [--arms two_link,three_link,panda]
                                          [--fifo] [--json]

Per arm, one controller with a Franka's conventions (gravity left to the robot, 1000 N·m/s, a zero first
command, the limits clamped) is stepped ``--calls`` times against our plant (the step's RK4, advanced between
the calls, untimed) under the paper's force; each ``update`` is timed on its own with ``perf_counter_ns``,
the garbage collector off, as a robot's loop would run it. Meanwhile ``--burners`` processes spin (a busy
loop each), so that the controller shares its core as it would on a loaded robot PC. It prints the median,
p99, p99.9 and the worst call per arm [µs], the 1-minute load average before and after, and the verdict
against the issue's bounds: p99.9 ≤ 100 µs on the Panda is required, ≤ 20 µs the goal.

``--fifo`` runs the timed loop under SCHED_FIFO (root only; what a real-time robot loop uses): the kernel
then preempts it only for higher-priority work, and the tail is nearer the controller's own. It rests 20 ms
every 2000 calls (untimed), so that the kernel's real-time throttling (a FIFO task may run 0.95 s a second)
does not stall it.

The Panda runs the certified controller in the configuration that certifies (``--f-max 1.5 --limit 0.1
--accel-limit 3 --brake-decel 3 --speed-limit 0.5``); the two-link and the three-link their defaults.
"""

from __future__ import annotations

import sys

from smrac.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--controller-object", *sys.argv[1:]]))
