"""smrac: switched model reference admittance control for safe physical human-robot interaction.

The public names, by layer (each module's docstring gives its equations):

- math: :mod:`smrac.arm`, :mod:`smrac.reference`, :mod:`smrac.mrac`,
  :mod:`smrac.controller`, :mod:`smrac.cqlf`
- model and step: :class:`SimConfig`, :func:`build`, :class:`System`, :mod:`smrac.step`
- loops: :func:`run` (offline), :class:`RealtimeLoop` (background thread)
- faces: :mod:`smrac.cli` (the dashboard lives in the separate ``app`` package)
"""

from smrac.config import PAPER_MODELS, PAPER_P, SimConfig
from smrac.csv_log import read_hand_csv, write_csv
from smrac.errors import ConfigError, CqlfError, SimulationError, SmracError, UrdfError
from smrac.realtime import RealtimeLoop, Snapshot
from smrac.reference import Cell, Partition
from smrac.robot.two_link import ArmGeometry, load_arm
from smrac.sim import RunResult, Summary, run
from smrac.system import System, build
from smrac.urdf import DEFAULT_URDF

__all__ = [
    "DEFAULT_URDF",
    "PAPER_MODELS",
    "PAPER_P",
    "ArmGeometry",
    "Cell",
    "ConfigError",
    "CqlfError",
    "Partition",
    "RealtimeLoop",
    "RunResult",
    "SimConfig",
    "SimulationError",
    "SmracError",
    "Snapshot",
    "Summary",
    "System",
    "UrdfError",
    "build",
    "load_arm",
    "read_hand_csv",
    "run",
    "write_csv",
]

__version__ = "0.1.0"
