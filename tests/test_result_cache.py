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
    target = sources / "certify" / "tracking.py"  # a module in a subpackage counts
    target.write_bytes(target.read_bytes().replace(b"SAMPLE_FACTOR = ", b"SAMPLE_FACTOR =  ", 1))
    assert _key(SimConfig(), sources=sources) != before
    (sources / "certify" / "tracking.py").unlink()  # a file gone is a change too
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
    (entry,) = cache_on.glob("probe-*.json")
    entry.write_bytes(b"not a pickle")
    assert _result_cache.cached("probe", compute, (1, 2)) == 42 and len(calls) == 2

    def fails() -> int:
        raise ValueError("no")

    with pytest.raises(ValueError, match="no"):
        _result_cache.cached("probe", fails, (3,))
    assert len(list(cache_on.glob("probe-*.json"))) == 1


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
    assert len(list(tmp_path.glob("certify-*.json"))) == 1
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
    lmi = [next(line for line in out.splitlines() if line.strip().startswith("cvxpy:")) for out in outs]
    assert lmi[0] == lmi[1] and "found a CQLF" in lmi[0]
    assert any(p.name.startswith("cqlf-") for p in cache_on.iterdir())


# --- the cache is never the source of a verdict it cannot check (issue 25, item 2) ---------------------------

_NO_CQLF = ((-0.1, 1.0, -10.0, -0.1), (-0.1, 10.0, -1.0, -0.1))  # two stable foci, turned: no common P
_HAS_CQLF = ((0.0, 1.0, -5.0, -9.0), (0.0, 1.0, -20.0, -25.0))  # the paper's models
_Q = (1e-3, 0.0, 0.0, 1e-3) * 2


def _entry(cache: pathlib.Path, kind: str) -> pathlib.Path:
    (entry,) = (p for p in cache.iterdir() if p.name.startswith(f"{kind}-"))
    return entry


def _at_key(cache: pathlib.Path, kind: str, inputs: object) -> list[pathlib.Path]:
    """Every name an entry for ``inputs`` may have (this format's, and the pickles of the first)."""
    digest = _result_cache.key(kind, inputs, ())
    return [cache / f"{kind}-{digest}.json", cache / f"{kind}-{digest}.pickle"]


def _solve(models: tuple[tuple[float, ...], ...]) -> object:
    from smrac import lyapunov

    lyapunov._solve_cached.cache_clear()  # the in-process cache in front of the disk's
    return lyapunov._solve_cached(tuple(x for A in models for x in A), _Q, len(models))


def test_an_entry_copied_under_another_key_is_computed_again(
        cache_on: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _result_cache.cached("probe", lambda: "for a", ("a",)) == "for a"
    first = _entry(cache_on, "probe")
    assert _result_cache.cached("probe", lambda: "for b", ("b",)) == "for b"
    (second,) = set(cache_on.iterdir()) - {first}
    shutil.copyfile(first, second)
    capsys.readouterr()
    assert _result_cache.cached("probe", lambda: "for b", ("b",)) == "for b"
    err = capsys.readouterr().err
    assert err.startswith("smrac: result cache entry ") and err.count("\n") == 1 and "computed again" in err
    assert _result_cache.cached("probe", lambda: "not computed", ("b",)) == "for b"  # overwritten: a hit


def test_a_pickle_at_a_key_is_never_unpickled(cache_on: pathlib.Path, tmp_path: pathlib.Path) -> None:
    import pickle

    marker = tmp_path / "code ran"

    class Payload:
        def __reduce__(self) -> tuple[object, ...]:
            return (pathlib.Path.touch, (marker,))

    cache_on.mkdir()
    for path in _at_key(cache_on, "probe", (1,)):
        path.write_bytes(pickle.dumps(Payload()))
    assert _result_cache.cached("probe", lambda: 7, (1,)) == 7
    assert not marker.exists()


def test_a_fifo_at_a_key_does_not_block(tmp_path: pathlib.Path) -> None:
    cache = tmp_path / "cache"
    env = {**os.environ, "SMRAC_NO_RESULT_CACHE": "0", "SMRAC_CACHE_DIR": str(cache), "PYTHONPATH": str(_REPO)}
    script = "from smrac import _result_cache; print(_result_cache.cached('probe', lambda: 7, (1,)))"
    key_script = "from smrac import _result_cache; print(_result_cache.key('probe', (1,), ()))"
    digest = subprocess.run([sys.executable, "-c", key_script], env=env, capture_output=True, text=True,
                            check=True, timeout=60).stdout.strip()  # the key in that environment
    cache.mkdir()
    for suffix in (".json", ".pickle"):
        os.mkfifo(cache / f"probe-{digest}{suffix}")
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=30)
    assert done.returncode == 0 and done.stdout == "7\n", done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("stored", [b"[1, 2]", b'{"format": 2}', b"\xff\xfe", b"{" * 100_000],
                         ids=["a list", "no result", "not UTF-8", "nested too deep"])
def test_an_entry_of_the_wrong_shape_is_computed_again(cache_on: pathlib.Path, stored: bytes) -> None:
    import pickle

    from smrac.cqlf import CqlfReport

    cache_on.mkdir()
    inputs = (tuple(x for A in _HAS_CQLF for x in A), _Q, 2)
    json_path, pickle_path = _at_key(cache_on, "cqlf", inputs)
    json_path.write_bytes(stored)
    pickle_path.write_bytes(pickle.dumps({"P": [1, 2]}))
    report = _solve(_HAS_CQLF)
    assert isinstance(report, CqlfReport) and report.feasible


def test_a_cqlf_entry_whose_p_fails_the_models_lmis_is_not_used(cache_on: pathlib.Path) -> None:
    """A forged entry at the right key, for models with no common Lyapunov matrix, that claims one (the P of the
    paper's models): the P is checked against the models' LMIs, and the problem solved again."""
    import json
    import pickle

    good = _solve(_HAS_CQLF)
    assert good.feasible  # type: ignore[attr-defined]
    for entry in list(cache_on.iterdir()):
        entry.unlink()
    assert not _solve(_NO_CQLF).feasible  # type: ignore[attr-defined]
    entry = _entry(cache_on, "cqlf")
    if entry.suffix == ".json":
        stored = json.loads(entry.read_text())
        stored["result"].update(good.as_dict())  # type: ignore[attr-defined]
        entry.write_text(json.dumps(stored))
    else:  # the first format's pickle
        entry.write_bytes(pickle.dumps(good))
    report = _solve(_NO_CQLF)
    assert not report.feasible and "no CQLF exists" in report.message  # type: ignore[attr-defined]


def test_a_cqlf_entry_copied_from_other_models_is_not_used(cache_on: pathlib.Path) -> None:
    assert _solve(_HAS_CQLF).feasible  # type: ignore[attr-defined]
    good = _entry(cache_on, "cqlf")
    assert not _solve(_NO_CQLF).feasible  # type: ignore[attr-defined]
    (bad,) = set(cache_on.iterdir()) - {good}
    shutil.copyfile(good, bad)
    assert not _solve(_NO_CQLF).feasible  # type: ignore[attr-defined]


@pytest.mark.slow
def test_a_copied_certify_entry_gives_the_verdict_of_its_own_configuration(
        cache_on: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's case: the entry of a configuration that holds, copied over the key of one that run refuses
    (dt = 0.01 s, K_p = 25, K_d = 10): certify prints that one's own verdict, as with no cache, and says that
    the entry did not match."""
    from smrac.cli import main

    holds = ["certify", "--controller", "certified"]
    fails = [*holds, "--dt", "0.01", "--kp", "25", "--kd", "10"]
    first = main(holds), capsys.readouterr().out
    assert "safety (controller certified" in first[1] and ": holds" in first[1]
    entry = _entry(cache_on, "certify")
    entry.unlink()
    fresh = main(fails), capsys.readouterr().out
    assert "does NOT hold" in fresh[1] and "dt = 0.01 s" in fresh[1]
    other = _entry(cache_on, "certify")
    main(holds)
    capsys.readouterr()
    (entry,) = set(cache_on.glob("certify-*")) - {other}
    shutil.copyfile(entry, other)
    again = main(fails), capsys.readouterr()
    assert (again[0], again[1].out) == fresh
    assert "did not match" in again[1].err and "Traceback" not in again[1].err


@pytest.mark.slow
def test_a_certify_entry_of_the_wrong_shape_is_computed_again(
        cache_on: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    import pickle

    from smrac.cli import main

    fresh = main(["certify"]), capsys.readouterr().out
    entry = _entry(cache_on, "certify")
    entry.write_bytes(b'{"result": [1, 2, 3]}' if entry.suffix == ".json" else pickle.dumps((1, 2, 3)))
    again = main(["certify"]), capsys.readouterr()
    assert (again[0], again[1].out) == fresh
