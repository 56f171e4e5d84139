"""The Dask backend on a loopback LocalCluster: the local backend's rows, bit for bit, and a
killed worker's variants rescheduled."""

from __future__ import annotations

import json
import os
import signal

import pytest

from quadsim import sweep
from quadsim.errors import ConfigError
from quadsim.sweep.backends import DaskBackend, LocalBackend

SPEC = sweep.SweepSpec(
    axes=(sweep.Axis("leg.calf_length", 0.18, 0.22, 3), sweep.Axis("payload_mass", 4.0, 8.0, 2)),
    duration=3.5,  # a steady cycle: walking, warnings and sizing figures are the real ones
)


def table(rows):
    return json.dumps(rows, sort_keys=True)


@pytest.fixture(scope="module")
def cluster():
    """LocalCluster(n_workers=2, processes=True, threads_per_worker=1) on 127.0.0.1."""
    with DaskBackend("local:2") as backend:
        yield backend


@pytest.fixture(scope="module")
def local_rows():
    with LocalBackend(2) as backend:
        return sweep.run_sweep(SPEC, progress=False, backend=backend)


def test_the_cluster_is_two_single_threaded_processes_on_loopback(cluster):
    threads = cluster.client.nthreads()
    assert sorted(threads.values()) == [1, 1]
    assert all(addr.startswith("tcp://127.0.0.1:") for addr in threads)


def test_dask_gives_the_local_backends_rows_bit_for_bit(cluster, local_rows, tmp_path):
    rows = sweep.run_sweep(SPEC, progress=False, backend=cluster, out=tmp_path)
    assert table(rows) == table(local_rows)
    assert all(r["status"] == "ok" and r["walks"] for r in rows)


def test_a_killed_workers_variants_are_rescheduled(cluster, local_rows):
    client, killed = cluster.client, []

    def kill_a_busy_worker(row):
        if killed:
            return
        busy = [addr for addr, keys in client.processing().items() if keys]
        if busy:
            killed.append(busy[0])
            pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
            os.kill(pid, signal.SIGKILL)  # a crash mid-variant, not a clean shutdown

    rows = sweep.run_sweep(SPEC, progress=False, backend=cluster, on_row=kill_a_busy_worker)
    assert killed, "no worker was busy when the first row landed"
    assert killed[0] not in client.nthreads()  # it died; its nanny started a new one
    assert table(rows) == table(local_rows)


def test_cli_on_dask_writes_the_local_cli_tables(tmp_path, load_script):
    cli = load_script("sweep")
    args = ["--param", "speed=0.3:0.5:2", "--duration", "2", "--quiet", "--no-size"]
    assert cli.main([*args, "--workers", "2", "--out", str(tmp_path / "a")]) == 0
    assert cli.main([*args, "--scheduler", "local:2", "--out", str(tmp_path / "b")]) == 0
    for name in ("results.json", "results.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_bad_schedulers_are_refused(tmp_path, load_script):
    with pytest.raises(ConfigError, match="local:N with N >= 1"):
        DaskBackend("local:zero")
    cli = load_script("sweep")
    args = ["--param", "speed=0.3:0.5:2", "--out", str(tmp_path), "--quiet"]
    assert cli.main([*args, "--scheduler", "local:2", "--workers", "2"]) == 2
