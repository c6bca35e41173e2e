"""The paper's simulation (Sec. 5): 60 s of F = (7.5 sin 0.5t, 7.5 cos 0.5t) N on the two-link arm.

Prints the summary and writes the four figures of the paper to ``figures/``:
the admittance output against ±L, the adaptive gains, the XY path, the torques.
Same as ``smrac run --scenario paper --figures figures/``.
"""

from smrac.cli import format_summary
from smrac.config import SimConfig
from smrac.figures import write_figures
from smrac.sim import run
from smrac.system import build

result = run(build(SimConfig()))
print(format_summary(result.summary, scenario="paper"))
for path in write_figures(result, "figures"):
    print("wrote", path)
