"""Sweeps on a real Dask cluster: the table equals the in-process one, also when a worker is killed mid-sweep.

The cluster is a scheduler and one-thread workers started as processes on the
loopback interface, as ``dask scheduler`` and ``dask worker`` would be (the same
interpreter's ``python -m distributed.cli...``): two workers for the module, and
one cluster of its own for the test that kills the scheduler. ``--workers`` starts
a LocalCluster in this process. Equal means every column, value for value, with
NaN equal to NaN (a figure that does not apply to a controller is NaN).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import multiprocessing
import os
import pathlib
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import distributed
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from smrac import cli
from smrac.cli import parse_grid
from smrac.config import SimConfig
from smrac.distributed import RESOURCE, _rows, chunk_threads, dask_runner
from smrac.errors import ClusterError, ConfigError
from smrac.results import local_runner, run_sweep
from smrac.sweep import Sweep

START_TIMEOUT_S = 60  # a worker imports smrac (numpy, numba, scipy) before it joins
UNREACHABLE = "tcp://127.0.0.1:1"  # port 1 (tcpmux): nothing listens there
SWEEP_FLAGS = ["--controller", "paper,certified", "--grid", "force_amplitude=0:20:3", "--grid",
               "force_omega=0.05:3:3", "--duration", "0.5", "--chunk", "4"]


@dataclasses.dataclass
class Cluster:
    address: str
    client: distributed.Client  # the test's own client, to look at the cluster
    scheduler: subprocess.Popen[bytes]
    logs: pathlib.Path

    def worker_pids(self) -> dict[str, int]:
        pids: dict[str, int] = self.client.run(os.getpid)
        return pids


def _spawn(args: list[str], log: pathlib.Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as out:  # in its own session, so that teardown ends the nanny's worker too
        return subprocess.Popen([sys.executable, "-m", *args], stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)


def _end(proc: subprocess.Popen[bytes]) -> None:
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue


@contextlib.contextmanager
def start_cluster(logs: pathlib.Path, workers: int) -> Iterator[Cluster]:
    """A scheduler and ``workers`` workers (nanny, 1 thread each) on 127.0.0.1, all ended on leaving."""
    file = logs / "scheduler.json"
    procs = [_spawn(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(file), "--idle-timeout", "600"], logs / "scheduler.log")]
    client = None
    try:
        for k in range(workers):  # --death-timeout: a worker left behind ends when the scheduler is gone
            procs.append(_spawn(["distributed.cli.dask_worker", "--scheduler-file", str(file), "--host",
                                 "127.0.0.1", "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                                 "--death-timeout", "30"], logs / f"worker-{k}.log"))
        deadline = time.monotonic() + START_TIMEOUT_S
        while not file.is_file():
            assert time.monotonic() < deadline, (logs / "scheduler.log").read_text()
            assert procs[0].poll() is None, (logs / "scheduler.log").read_text()
            time.sleep(0.1)
        client = distributed.Client(scheduler_file=str(file), set_as_default=False, timeout=START_TIMEOUT_S)
        client.wait_for_workers(workers, timeout=START_TIMEOUT_S)
        yield Cluster(client.scheduler.address, client, procs[0], logs)
    finally:
        if client is not None:
            client.close()
        for proc in reversed(procs):
            _end(proc)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """Two workers, for the module."""
    with start_cluster(tmp_path_factory.mktemp("dask"), workers=2) as running:
        yield running


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _sweep_table(tmp_path: pathlib.Path, name: str, *flags: str) -> pa.Table:
    out = tmp_path / f"{name}.parquet"
    assert _main(["sweep", *SWEEP_FLAGS, "--out", str(out), "--json", *flags]) == 0
    return pq.read_table(out)


def _same(x: Any, y: Any) -> bool:
    return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))


def assert_same_table(got: pa.Table, want: pa.Table) -> None:
    """Every column equal, value for value (NaN equal to NaN), and each scenario once, in order."""
    assert got.schema == want.schema
    assert got["scenario"].to_pylist() == list(range(want.num_rows))
    for name in want.column_names:
        a, b = got[name].to_pylist(), want[name].to_pylist()
        bad = [i for i, (x, y) in enumerate(zip(a, b, strict=True)) if not _same(x, y)]
        assert not bad, f"{name} differs at rows {bad[:5]}: {a[bad[0]]!r} != {b[bad[0]]!r}"


@pytest.fixture(scope="module")
def in_process(tmp_path_factory: pytest.TempPathFactory) -> pa.Table:
    """The table of SWEEP_FLAGS run in this process."""
    return _sweep_table(tmp_path_factory.mktemp("local"), "local")


def test_sweep_on_a_scheduler_equals_in_process(cluster: Cluster, in_process: pa.Table,
                                                tmp_path: pathlib.Path) -> None:
    table = _sweep_table(tmp_path, "dask", "--scheduler", cluster.address)
    assert table.num_rows == 2 * 3 * 3
    assert_same_table(table, in_process)
    assert not (tmp_path / "dask.parquet.parts").exists()


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_loses_only_its_chunk(cluster: Cluster, tmp_path: pathlib.Path) -> None:
    """SIGKILL the worker running a chunk as the first result arrives: the scheduler gives that chunk to
    the other worker (the nanny starts a new one), and the table still has each scenario once."""
    # 8 chunks of about 0.5 s on one thread (40 scenarios x 15 000 steps), so that a kill lands mid-chunk
    sweep = Sweep(base=SimConfig(), grid=(parse_grid("force_amplitude=0:20:320"),), duration=15.0, chunk=40)
    want = run_sweep(sweep, tmp_path / "local.parquet", runner=local_runner())[0]
    before = cluster.worker_pids()
    killed: list[tuple[str, list[str]]] = []

    def kill_one(n: int) -> None:
        if killed:
            return
        running = {w: list(keys) for w, keys in cluster.client.processing().items() if keys}
        assert running, "no chunk in flight when the first result arrived"
        address, keys = next(iter(running.items()))
        os.kill(before[address], signal.SIGKILL)
        killed.append((address, keys))

    got = run_sweep(sweep, tmp_path / "dask.parquet", runner=dask_runner(scheduler=cluster.address),
                    progress=kill_one)[0]
    assert killed and killed[0][1], "the killed worker had a chunk to lose"
    assert_same_table(got, want)
    cluster.client.wait_for_workers(2, timeout=START_TIMEOUT_S)  # the nanny's new worker, for the tests after
    assert before[killed[0][0]] not in cluster.worker_pids().values()


def test_a_lost_scheduler_stops_the_sweep_in_one_line_and_resume_completes_it(tmp_path: pathlib.Path) -> None:
    """SIGKILL the scheduler as the first chunk arrives: the sweep stops with a ClusterError naming the chunk
    (no hang), the chunks done stay on disk, and --resume in this process completes the table."""
    sweep = Sweep(base=SimConfig(), grid=(parse_grid("force_amplitude=0:20:24"),), duration=2.0, chunk=4)
    want = run_sweep(sweep, tmp_path / "local.parquet", runner=local_runner())[0]
    out = tmp_path / "dask.parquet"
    (tmp_path / "dask").mkdir()
    with start_cluster(tmp_path / "dask", workers=1) as lonely:

        def kill_scheduler(n: int) -> None:
            if lonely.scheduler.poll() is None:
                os.killpg(lonely.scheduler.pid, signal.SIGKILL)
                lonely.scheduler.wait()

        with pytest.raises(ClusterError, match=r"^chunk \d+ \(scenarios \d+ to \d+\) was lost on the cluster \(.+\); "
                                             r"the chunks done are kept: rerun with --resume$"):
            run_sweep(sweep, out, runner=dask_runner(scheduler=lonely.address), progress=kill_scheduler)
    parts = sorted(out.with_name("dask.parquet.parts").glob("part-*.parquet"))
    assert 1 <= len(parts) < len(sweep.chunks())
    got, resumed = run_sweep(sweep, out, resume=True, runner=local_runner())
    assert resumed == len(parts)
    assert_same_table(got, want)


def test_a_closed_connection_to_the_scheduler_is_one_line_exit_3_and_resume_completes_it(
        cluster: Cluster, in_process: pa.Table, tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The second chunk's result cannot be fetched: its connection closed (Dask's CommClosedError, which a
    scheduler lost mid-gather gives instead of a cancellation). One line naming the chunk, status 3, the
    first chunk's part kept; --resume without the cluster completes the table."""
    real = distributed.Future.result
    calls: list[int] = []

    def result(self: distributed.Future, timeout: float | None = None) -> Any:
        calls.append(1)
        if len(calls) == 2:
            raise distributed.comm.CommClosedError("in <TCP (closed) ConnectionPool.gather>: Stream is closed")
        return real(self, timeout)

    monkeypatch.setattr(distributed.Future, "result", result)
    out = tmp_path / "s.parquet"
    assert _main(["sweep", *SWEEP_FLAGS, "--out", str(out), "--json", "--scheduler", cluster.address]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert re.fullmatch(r"smrac: error: chunk \d+ \(scenarios \d+ to \d+\) was lost on the cluster \(CommClosedError: "
                        r"in <TCP \(closed\) ConnectionPool.gather>: Stream is closed\); the chunks done are kept: "
                        r"rerun with --resume\n", err), err
    assert len(list(out.with_name("s.parquet.parts").glob("part-*.parquet"))) == 1
    monkeypatch.setattr(distributed.Future, "result", real)
    assert _main(["sweep", *SWEEP_FLAGS, "--out", str(out), "--json", "--resume"]) == 0
    assert_same_table(pq.read_table(out), in_process)


@dataclasses.dataclass
class _Finished:
    """A future whose result raises ``error``; ``status`` is Dask's ("error": the task itself raised it)."""

    status: str
    error: Exception

    def result(self) -> Any:
        raise self.error


def test_a_chunk_s_own_exception_is_not_a_cluster_failure() -> None:
    own = ValueError("a bug in the chunk")
    with pytest.raises(ValueError, match="a bug in the chunk"):
        _rows(_Finished("error", own), "chunk 3 (scenarios 12 to 15)")
    for status in ("finished", "lost", "pending"):
        with pytest.raises(ClusterError, match=r"^chunk 3 \(scenarios 12 to 15\) was lost on the cluster "
                                               r"\(CommClosedError: closed\); the chunks done are kept"):
            _rows(_Finished(status, distributed.comm.CommClosedError("closed")), "chunk 3 (scenarios 12 to 15)")


def test_the_exit_status_of_a_failed_cluster_is_documented(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["sweep", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "3 when the Dask cluster fails under the sweep" in text and "--resume" in text
    docs = " ".join((pathlib.Path(__file__).parent.parent / "docs" / "sweeps.md").read_text(encoding="utf-8").split())
    assert "**exit status 3**" in docs


def test_local_cluster_of_two_workers_equals_in_process(in_process: pa.Table, tmp_path: pathlib.Path) -> None:
    before = set(multiprocessing.active_children())
    table = _sweep_table(tmp_path, "local-cluster", "--workers", "2")
    assert_same_table(table, in_process)
    assert set(multiprocessing.active_children()) <= before  # the cluster's workers have ended


def test_a_worker_of_two_threads_takes_one_chunk_at_a_time(tmp_path: pathlib.Path) -> None:
    """A local cluster of 1 worker x 2 threads gives each worker the resource, so the chunks ask for it
    (one at a time, on both threads); the table is the same, and the runner closes its cluster at the end."""
    sweep = Sweep(base=SimConfig(), grid=(parse_grid("force_amplitude=0:20:6"),), duration=0.2, chunk=2)
    want = run_sweep(sweep, tmp_path / "local.parquet", runner=local_runner(1))[0]
    runner = dask_runner(workers=1, threads_per_worker=2)
    info = runner.client.scheduler_info()["workers"]
    assert [(w["nthreads"], w["resources"]) for w in info.values()] == [(2, {RESOURCE: 1})]
    got = run_sweep(sweep, tmp_path / "dask.parquet", runner=runner)[0]
    assert_same_table(got, want)
    assert runner.closed and runner.cluster is not None and runner.cluster.status.name == "closed"


def test_unreachable_scheduler_is_one_line_and_exit_2_fast(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "s.parquet"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "smrac", "sweep", *SWEEP_FLAGS, "--out", str(out),
                           "--scheduler", UNREACHABLE], capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == f"smrac: error: scheduler = '{UNREACHABLE}': no Dask scheduler answered within 5 s\n"
    assert elapsed < 15
    assert not out.with_name("s.parquet.parts").exists()  # it failed before the sweep touched the disk


@pytest.mark.parametrize(("address", "detail"), [
    ("http://127.0.0.1:8786", " (unknown address scheme 'http'"),  # then Dask's list of schemes
    ("127.0.0.1", " (missing port number in address '127.0.0.1')"),
    ("tcp://127.0.0.1:99999", ""),
])
def test_a_malformed_address_is_refused_before_connecting(address: str, detail: str) -> None:
    t0 = time.monotonic()
    with pytest.raises(ConfigError) as err:
        dask_runner(scheduler=address)
    assert str(err.value).startswith(f"scheduler = {address!r}: is not a scheduler address like tcp://HOST:PORT{detail}")
    assert time.monotonic() - t0 < 1


@pytest.mark.parametrize(("flags", "named"), [
    (["--workers", "2"], "workers = 2"),
    (["--scheduler", "tcp://127.0.0.1:8786"], "scheduler = 'tcp://127.0.0.1:8786'"),
])
def test_without_dask_the_flags_say_how_to_install_it(flags: list[str], named: str, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str],
                                                      tmp_path: pathlib.Path) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    assert _main(["sweep", *SWEEP_FLAGS, "--out", str(tmp_path / "s.parquet"), *flags]) == 2
    err = capsys.readouterr().err
    assert err == f"smrac: error: {named}: needs Dask, which is not installed: pip install 'smrac[dask]'\n"


@pytest.mark.parametrize(("nthreads", "slots", "threads"), [
    (1, None, 1), (4, None, 1),  # no resource asked for: Dask runs a chunk per thread
    (4, 1, 4), (4, 2, 2), (4, 8, 1), (3, 2, 1), (2, 0.5, 2),  # a chunk at a time per slot
])
def test_chunk_threads(nthreads: int, slots: float | None, threads: int) -> None:
    assert chunk_threads(nthreads, slots) == threads
