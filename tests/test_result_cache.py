"""The result cache (smrac/_result_cache.py) never returns a stale verdict: any change of what a result
depends on (any field of the configuration, the URDF's bytes, any source file of smrac, a package's version,
a NUMBA_ or SMRAC_ variable) gives another key, and a hit prints exactly what a miss prints."""

from __future__ import annotations

import copy
import dataclasses
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

from smrac import _result_cache
from smrac.config import SimConfig
from smrac.urdf import DEFAULT_URDF

_REPO = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture
def cache_on(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> pathlib.Path:
    monkeypatch.setenv("SMRAC_NO_RESULT_CACHE", "0")
    monkeypatch.setenv("SMRAC_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _key(config: SimConfig, files: tuple[pathlib.Path, ...] = (DEFAULT_URDF,), **kwargs: pathlib.Path) -> str:
    return _result_cache.key("certify", config, files, **kwargs)


def test_every_field_of_the_configuration_is_in_the_key() -> None:
    """Each field in turn set to a value no other field holds (bypassing validation, so that every field
    can be tried the same way): each gives its own key."""
    base = SimConfig()
    keys = {_key(base)}
    for field in dataclasses.fields(SimConfig):
        changed = copy.copy(base)
        object.__setattr__(changed, field.name, ("changed", field.name))
        keys.add(_key(changed))
    assert len(keys) == 1 + len(dataclasses.fields(SimConfig))


@pytest.mark.parametrize(("field", "value"), [("phi", 0.2000000001), ("dt", 0.002), ("f_max", 19.0),
                                              ("payload_max", 0.3), ("x_d", (0.0, 0.31))])
def test_a_real_change_of_a_field_misses(field: str, value: object) -> None:
    assert _key(SimConfig()) != _key(dataclasses.replace(SimConfig(), **{field: value}))


def test_a_changed_urdf_misses(tmp_path: pathlib.Path) -> None:
    urdf = tmp_path / "arm.urdf"
    shutil.copy(DEFAULT_URDF, urdf)
    config = SimConfig(urdf=str(urdf))
    before = _key(config, (urdf,))
    text = urdf.read_text()
    urdf.write_text(text.replace("</robot>", "<!-- edited -->\n</robot>"))
    assert _key(config, (urdf,)) != before


def test_a_changed_source_file_misses(tmp_path: pathlib.Path) -> None:
    sources = tmp_path / "smrac"
    shutil.copytree(pathlib.Path(_result_cache.__file__).parent, sources,
                    ignore=shutil.ignore_patterns("__pycache__"))
    before = _key(SimConfig(), sources=sources)
    target = sources / "tracking.py"
    target.write_bytes(target.read_bytes().replace(b"SAMPLE_FACTOR = ", b"SAMPLE_FACTOR =  ", 1))
    assert _key(SimConfig(), sources=sources) != before
    (sources / "tracking.py").unlink()  # a file gone is a change too
    assert len({before, _key(SimConfig(), sources=sources)}) == 2


def test_a_package_version_or_a_numba_variable_misses(monkeypatch: pytest.MonkeyPatch) -> None:
    before = _key(SimConfig())
    real = _result_cache._version
    monkeypatch.setattr(_result_cache, "_version", lambda p: "0.0" if p == "numba" else real(p))
    assert _key(SimConfig()) != before
    monkeypatch.setattr(_result_cache, "_version", real)
    monkeypatch.setenv("NUMBA_OPT", "0")
    assert _key(SimConfig()) != before


def test_a_corrupt_entry_is_computed_again_and_an_error_is_not_kept(cache_on: pathlib.Path) -> None:
    calls: list[int] = []

    def compute() -> int:
        calls.append(1)
        return 42

    assert _result_cache.cached("probe", compute, (1, 2)) == 42
    assert _result_cache.cached("probe", compute, (1, 2)) == 42 and len(calls) == 1  # a hit
    (entry,) = cache_on.glob("probe-*.pickle")
    entry.write_bytes(b"not a pickle")
    assert _result_cache.cached("probe", compute, (1, 2)) == 42 and len(calls) == 2

    def fails() -> int:
        raise ValueError("no")

    with pytest.raises(ValueError, match="no"):
        _result_cache.cached("probe", fails, (3,))
    assert len(list(cache_on.glob("probe-*.pickle"))) == 1


def test_off_means_off(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SMRAC_NO_RESULT_CACHE", "1")
    monkeypatch.setenv("SMRAC_CACHE_DIR", str(tmp_path))
    assert _result_cache.cached("probe", lambda: 1, ()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("argv", [["certify"], ["certify", "--json", "--phi", "0.25"],
                                  ["certify", "--payload-max", "2", "--mass-tolerance", "0.1",
                                   "--sensor-error", "0.5"]])
def test_a_hit_prints_what_a_miss_prints(argv: list[str], tmp_path: pathlib.Path) -> None:
    """Byte for byte and with the same exit status, against the cache turned off. The last case's
    certificate does not hold (its torque, at x_d already: the cheapest failure with a plant set, 3 s a run
    against 8 s for a payload of 0.5 kg, which fails only at the largest box's search)."""
    def certify(**env: str) -> tuple[int, str]:
        done = subprocess.run([sys.executable, "-m", "smrac", *argv], cwd=_REPO, capture_output=True, text=True,
                              timeout=600, env={**os.environ, **env})
        return done.returncode, done.stdout

    off = certify(SMRAC_NO_RESULT_CACHE="1")
    assert ("does NOT hold" in off[1]) == ("--payload-max" in argv)  # the cases are what they say they are
    on = {"SMRAC_NO_RESULT_CACHE": "0", "SMRAC_CACHE_DIR": str(tmp_path)}
    assert certify(**on) == off  # the miss
    assert len(list(tmp_path.glob("certify-*.pickle"))) == 1
    assert certify(**on) == off  # the hit


def test_a_new_configuration_on_solved_models_does_not_import_cvxpy(cache_on: pathlib.Path) -> None:
    """cvxpy's CQLF for the models is kept across commands: certify at another φ (a configuration the result
    cache has not seen) reuses it and never imports cvxpy, and prints the same LMI line."""
    script = ("import sys; from smrac.cli import main; main(['certify', '--phi', sys.argv[1]]); "
              "print('cvxpy imported:', 'cvxpy' in sys.modules)")
    env = {**os.environ, "PYTHONPATH": str(_REPO)}
    outs = [subprocess.run([sys.executable, "-c", script, phi], capture_output=True, text=True, env=env,
                           cwd=_REPO, timeout=900).stdout for phi in ("0.2", "0.25")]
    assert outs[0].rstrip().endswith("cvxpy imported: True")
    assert outs[1].rstrip().endswith("cvxpy imported: False")
    lmi = [next(line for line in out.splitlines() if line.startswith("cvxpy:")) for out in outs]
    assert lmi[0] == lmi[1] and "found a CQLF" in lmi[0]
    assert any(p.name.startswith("cqlf-") for p in cache_on.iterdir())
