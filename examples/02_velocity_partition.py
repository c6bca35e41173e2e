"""A switching surface with a velocity term: |Δ_m1 + c Δ_m2| ≤ (1−φ)L is compliant.

The paper's partition looks at position only, so the reference model enters the
stiff region at speed and overshoots by its braking distance. A row h = (1, c, −(1−φ)L)
makes the model brake *before* it reaches the threshold. This compares the largest
boundary violations for a few c, and builds one such partition by hand from cells.
"""

from smrac.config import SimConfig
from smrac.reference import Cell, Partition
from smrac.sim import run
from smrac.system import build

print(f"{'c [s]':>6} {'max|Δ_m1| [m]':>14} {'violation of L by Δ_1 [mm]':>27} {'switches':>9}")
for c in (0.0, 0.05, 0.1, 0.3):
    s = run(build(SimConfig(velocity_gain=c))).summary
    print(f"{c:>6.2f} {max(s.max_abs_dm1):>14.4f} {s.violation * 1e3:>27.2f} {sum(s.switches):>9d}")

# The same surface for c = 0.1, written as cells: a region may be a union of polyhedra.
threshold = 0.998
cells = (
    Cell(rows=((1.0, 0.1, -threshold), (-1.0, -0.1, -threshold)), strict=(False, False), model=0),
    Cell(rows=((-1.0, -0.1, threshold),), strict=(True,), model=1),
    Cell(rows=((1.0, 0.1, threshold),), strict=(True,), model=1),
)
s = run(build(SimConfig(partition=Partition(cells=cells)))).summary
print(f"hand-written cells, c = 0.1: violation {s.violation * 1e3:.2f} mm")
