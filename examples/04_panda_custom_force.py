"""The Franka Panda pushed by a force written in Python: a :class:`~smrac.forces.ForceTable`.

A table is a zero-order hold: row k's force (f_x, f_y[, f_z]) [N] holds from its time t_k [s] to the
next row's, and the force is zero after the last row, so a table ends with a zero row at the time the
push ends (a table whose last row pushes is refused: that row would never be applied). Here a hand
presses the gripper down 1 N for 1 s, then sideways 1 N along +y for 1 s, then lets go. The paper's
controller starts as a bare unit virtual mass (K_x(0) = 0), so 1 N moves the admittance fast; the
switch to the stiff model near ±L keeps it inside the box.

``SimConfig(arm="panda")`` brings the Panda's own x_d and safety box L from the catalogue
(:mod:`smrac.robot.catalog`), as ``smrac run --arm panda`` does. The Panda's files come with the
``robots`` extra (``pip install 'smrac[robots]'``). The first run compiles the chain's step (about a
minute); later runs load it from the cache and take a few seconds.
"""

import numpy as np

from smrac.config import SimConfig
from smrac.forces import ForceTable
from smrac.sim import run
from smrac.system import build

push = ForceTable(
    t=np.array([0.0, 1.0, 2.0]),
    f=np.array([[0.0, 0.0, -1.0],  # from 0 s: press down
                [0.0, 1.0, 0.0],  # from 1 s: push sideways
                [0.0, 0.0, 0.0]]),  # from 2 s: let go (the closing zero row)
    source="press, then push sideways",
)
config = SimConfig(arm="panda", force="table", force_table=push, duration=4.0)
system = build(config)
result = run(system)

lay = system.layout
print(f"Panda, controller {config.controller}, x_d = {config.x_d} m, L = {config.limit} m, force: {push.source}")
print(f"{'t [s]':>6}  {'F [N]':>20}  {'end-effector − x_d [mm]':>26}")
for t in (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 3.999):
    row = result.log[int(round(t / config.dt))]
    force = " ".join(f"{v:+6.2f}" for v in row[lay.columns("f")])
    offset = " ".join(f"{1e3 * v:+8.2f}" for v in row[lay.columns("ee")] - np.asarray(config.x_d))
    print(f"{row[lay.COL['t']]:6.3f}  {force:>20}  {offset:>26}")
summary = result.summary
print(f"status {summary.status}; largest |Δ_1| per axis (x y z) "
      f"{' '.join(f'{1e3 * v:.1f}' for v in summary.max_abs_d1)} mm, L = {1e3 * config.limit:g} mm, "
      f"violation of L {1e3 * summary.violation:.2f} mm")
