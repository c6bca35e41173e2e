"""``smrac identify --from LOG.csv``: the payload a run's log shows, as the settings of a model that carries it.

The log is in ``smrac run``'s CSV schema (``smrac run --out``, ``smrac franka --out``, the dashboard's
``--record``), of the arm the PARAMETERS describe: the controller's model (with any ``--tool-mass`` it already
had). It prints m and c with their standard errors, what the log did not excite, the torque the fit leaves,
and the flags ``--tool-mass M --tool-com X Y Z`` that put the estimate into the model (then ``--payload-max``
and ``--payload-com-max`` declare what is left for the certificate). ``--json``: one object.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING

from smrac.cli._flags import add_config_arguments, config_from_args
from smrac.cli._output import finite_json

if TYPE_CHECKING:
    from smrac.config import SimConfig
    from smrac.identify import PayloadEstimate

__all__ = ["add_identify_arguments", "cmd_identify"]


def add_identify_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="log", required=True, metavar="LOG.csv", help="a run's log (smrac run --out)")
    p.add_argument("--json", action="store_true", help="print the estimate as one JSON object")
    add_config_arguments(p)


def cmd_identify(args: argparse.Namespace) -> int:
    from smrac.identify import identify_payload, read_log
    from smrac.system import build

    config = config_from_args(args)
    system = build(config)
    est = identify_payload(system, *read_log(args.log, system))
    tool = float(config.tool_mass)
    if args.json:
        print(json.dumps(finite_json({"mass": est.mass, "com": list(est.com), "unseen": list(est.unseen),
                                      "mass_error": est.mass_error, "com_error": list(est.com_error),
                                      "residual_rms": est.residual_rms, "explained": est.explained,
                                      "rows": est.rows, "model_tool_mass": tool, "flags": _flags(est, config)}),
                         allow_nan=False))
        return 0
    com = ", ".join(f"{v * 1e3:.2f}" + ("" if math.isnan(e) else f" ± {e * 1e3:.2f}")
                    for v, e in zip(est.com, est.com_error, strict=True))
    model = f"with a {tool:g} kg tool" if tool else "with no tool"
    print(f"payload from {args.log} ({est.rows} rows; the model {model}):")
    print(f"  m = {est.mass:.4f} ± {est.mass_error:.4f} kg, c = ({com}) mm in the end-effector frame")
    if est.unseen:
        print(f"  not excited by the log: c_{', c_'.join(est.unseen)} (left at 0): move the arm, or turn the tool")
    print(f"  the fit leaves {est.residual_rms:.3g} N·m RMS per joint ({100.0 * est.explained:.2f} % of the "
          "unexplained torque explained)")
    print(f"  a model that carries it: {_flags(est, config)}")
    if est.mass < 0.0:
        print("  warning: a negative mass: the model is heavier than the arm the log shows", file=sys.stderr)
    return 0


def _flags(est: PayloadEstimate, config: SimConfig) -> str:
    """The tool flags of a model that carries the estimate, added to the tool the model already had."""
    m0 = float(config.tool_mass)
    c0 = [float(v) for v in config.tool_com] + [0.0] * (3 - len(config.tool_com))
    m, c = est.mass, est.com
    total = m0 + m
    com = [(m0 * a + m * b) / total if total != 0.0 else 0.0 for a, b in zip(c0, c, strict=True)]
    return f"--tool-mass {total:.4g} --tool-com " + " ".join(f"{v:.4g}" for v in com)
