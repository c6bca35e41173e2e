"""The simulation flags, made from the SimConfig fields, and the SimConfig they build.

Each field's name, type, help and unit live once, on the field
(:func:`smrac.config._param`); the flag ``--velocity-gain`` sets
``velocity_gain``, and so on. TOML (``--config``) can set any field.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import sys
import typing
from typing import Any

from smrac.config import SimConfig
from smrac.errors import ConfigError
from smrac.reference import Cell, Partition

__all__ = ["add_config_arguments", "config_fields", "config_from_args", "flag_of", "load_toml", "number"]


def number(text: str) -> float:
    """argparse type: a finite float (argparse names it in errors: "invalid number value")."""
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def config_fields() -> list[dataclasses.Field[Any]]:
    """The SimConfig fields that have a command-line flag, in declaration order."""
    return [f for f in dataclasses.fields(SimConfig) if f.metadata.get("flag")]


def flag_of(field: dataclasses.Field[Any]) -> str:
    return "--" + field.name.replace("_", "-")


def _help(field: dataclasses.Field[Any]) -> str:
    meta = field.metadata
    unit = f" [{meta['unit']}]" if meta["unit"] else ""
    default = meta["default_text"] or (
        " ".join(f"{v:g}" for v in field.default) if isinstance(field.default, tuple) else f"{field.default:g}"
        if isinstance(field.default, float) else str(field.default))
    return f"{meta['help']}{unit} ({default})"


def add_config_arguments(p: argparse.ArgumentParser, skip: tuple[str, ...] = ()) -> None:
    """One flag per SimConfig field marked ``flag`` (but the fields in ``skip``, which the command
    defines its own way), plus ``--config FILE.toml``."""
    g = p.add_argument_group("parameters (override --config)")
    g.add_argument("--config", metavar="FILE.toml", help="any SimConfig field, as TOML")
    add_field_arguments(g, tuple(f.name for f in config_fields() if f.name not in skip))


def add_field_arguments(p: argparse.ArgumentParser | argparse._ArgumentGroup, names: tuple[str, ...]) -> None:
    """The flags of the SimConfig fields ``names``, each as every command defines it (its help, unit, type)."""
    hints = typing.get_type_hints(SimConfig)
    for field in config_fields():
        if field.name not in names:
            continue
        kind = hints[field.name]
        options: dict[str, Any] = {"help": _help(field), "dest": field.name}
        if field.metadata.get("nargs"):
            options.update(type=number, nargs=field.metadata["nargs"], metavar="N")
        elif typing.get_origin(kind) is typing.Literal:
            options["choices"] = typing.get_args(kind)
        elif kind is float:
            options["type"] = number
        elif typing.get_origin(kind) is tuple:
            options.update(type=number, nargs=len(typing.get_args(kind)),
                           metavar=tuple(n.upper() for n in "xyz"[: len(typing.get_args(kind))]))
        else:  # str | None: a path
            options["type"] = str
        p.add_argument(flag_of(field), **options)


def config_from_args(args: argparse.Namespace, **extra: Any) -> SimConfig:
    """A SimConfig from --config TOML, then the flags, then ``extra`` (x_d and L not given: the arm's own)."""
    values: dict[str, Any] = {}
    if getattr(args, "config", None):
        values.update(load_toml(args.config))
    for field in config_fields():
        value = getattr(args, field.name, None)
        if value is not None:
            values[field.name] = tuple(value) if isinstance(value, list) else value
    values.update(extra)  # x_d and L left out: SimConfig brings the named arm's (smrac.config._arm_defaults)
    try:
        return SimConfig(**values)
    except TypeError as exc:  # a wrongly typed TOML value deep in a field
        raise ConfigError("config", getattr(args, "config", None), str(exc)) from exc


def load_toml(path: str) -> dict[str, Any]:
    """SimConfig fields from a TOML file; lists become tuples, [[partition]] becomes cells."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    file = pathlib.Path(path)
    if file.is_dir():
        raise ConfigError("config", path, "is a directory, not a TOML file")
    if not file.is_file():
        raise ConfigError("config", path, "no such file" if not file.exists() else "is not a regular file")
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError("config", path, f"is not valid TOML ({exc})") from exc
    except RecursionError:  # arrays or tables nested thousands deep: tomllib recurses once per level
        raise ConfigError("config", path, "nests arrays or tables too deeply to be read (no SimConfig field "
                                          "is more than a list of matrices)") from None
    except ValueError:  # int() refuses a literal of over 4300 digits
        raise ConfigError("config", path, f"holds an integer of thousands of digits: no parameter can be that large "
                                          f"(a float ends at {sys.float_info.max:.3g})") from None
    fields = {f.name for f in dataclasses.fields(SimConfig)}
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(f"config key {key!r}", value, f"is not a parameter (see {path})")
        _no_huge_integers(key, value)
        if key == "partition":
            out[key] = _partition(value)
        else:
            out[key] = _tuples(value)
    return out


def _no_huge_integers(key: str, value: Any, whole: Any = None) -> None:
    """ConfigError naming ``key`` when ``value`` holds an integer beyond the float range (TOML's integers
    have no bound, and every parameter is a float: ``float()`` would raise OverflowError)."""
    whole = value if whole is None else whole
    if isinstance(value, list):
        for item in value:
            _no_huge_integers(key, item, whole)
    elif isinstance(value, dict):
        for item in value.values():
            _no_huge_integers(key, item, whole)
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > sys.float_info.max:
        raise ConfigError(key, whole, f"holds an integer beyond the float range (±{sys.float_info.max:.3g}), "
                                      "too large for any parameter")


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


_CELL_KEYS = ("rows", "strict", "model")


def _partition(value: Any) -> Partition:
    """[[partition]] tables as a Partition; ConfigError naming the cell (counted from 0) that is wrong."""
    if not isinstance(value, list) or not value:
        raise ConfigError("partition", value, "must be [[partition]] tables, each with rows, strict and model")
    cells = []
    for k, table in enumerate(value):
        name = f"partition cell {k}"
        if not isinstance(table, dict) or sorted(table) != sorted(_CELL_KEYS):
            raise ConfigError(name, table, "needs exactly rows, strict and model")
        rows, strict = _tuples(table["rows"]), _tuples(table["strict"])
        if not isinstance(rows, tuple) or not all(isinstance(row, tuple) for row in rows):
            raise ConfigError(f"{name} rows", table["rows"], "must be a list of rows [h1, h2, h0]")
        if not isinstance(strict, tuple):
            raise ConfigError(f"{name} strict", table["strict"], "must be a list of true/false, one per row")
        try:
            cells.append(Cell(rows=rows, strict=strict, model=table["model"]))
        except ConfigError as exc:  # Cell cannot know its place in the file: say which cell it is
            raise ConfigError(exc.field.replace("partition cell", name, 1), exc.value, exc.reason) from exc
    return Partition(cells=tuple(cells))
