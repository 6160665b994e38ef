"""Batches on a real Dask cluster (loopback): same table as a local run, a killed worker, resume."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ehservo.scenario import Scenario, load_scenario
from ehservo.study.progress import Progress
from ehservo.study.runner import run_batch

distributed = pytest.importorskip("distributed")

# h = 2e-5 s makes a run ~50 ms, so a chunk of 4 runs is still busy when a worker is killed
SETS = ("sim.t_end=1.0", "sim.h=2e-5")
N_RUNS = 24
CHUNK = 4
CLUSTER_TIMEOUT = 60  # s: worker start-up (imports, numba cache load) on a loaded machine


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    cluster = distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
    )
    c = distributed.Client(cluster)
    try:
        c.wait_for_workers(2, timeout=CLUSTER_TIMEOUT)
        yield c
    finally:
        c.close()
        cluster.close()


@pytest.fixture(scope="module")
def base() -> Scenario:
    return load_scenario("paper-disturbance", SETS)


def _variants() -> list[dict[str, float]]:
    return [{"controller.smc.K": 2500.0 + 50.0 * i, "plant.k_v": 4e-5 + 1e-6 * i} for i in range(N_RUNS)]


@pytest.fixture(scope="module")
def local(base: Scenario) -> Any:
    return run_batch(base, _variants(), workers=1, chunk_size=CHUNK)


class KillOnFirstChunk(Progress):
    """Kills one busy Dask worker process as soon as the first chunk has come back."""

    def __init__(self, client: Any, total: int) -> None:
        super().__init__(total, "test", enabled=False)
        self.client = client
        self.killed: list[int] = []
        self.done_at_kill = -1
        self.victim_busy = False

    def update(self, n: int) -> None:
        super().update(n)
        if n and not self.killed:
            pids = self.client.run(os.getpid)
            busy = [w for w, tasks in self.client.processing().items() if tasks and w in pids]
            victim = busy[0] if busy else next(iter(pids))
            self.victim_busy = bool(busy)
            os.kill(pids[victim], signal.SIGKILL)
            self.killed.append(pids[victim])
            self.done_at_kill = self.done


def test_dask_table_equals_local_run_and_survives_a_killed_worker(
    client: Any, base: Scenario, local: Any, tmp_path: Path
) -> None:
    bar = KillOnFirstChunk(client, N_RUNS)
    table = run_batch(base, _variants(), dask=client, chunk_size=CHUNK, out_dir=tmp_path, progress=bar)
    assert bar.killed, "no worker was killed"
    assert bar.done_at_kill < N_RUNS and bar.victim_busy  # killed mid-batch, while running a chunk
    assert table.equals(local)
    assert table.meta["stats"]["computed"] == N_RUNS // CHUNK
    # the nanny replaced the killed worker
    deadline = time.monotonic() + CLUSTER_TIMEOUT
    while time.monotonic() < deadline and (len(client.scheduler_info()["workers"]) < 2):
        time.sleep(0.2)
    assert bar.killed[0] not in client.run(os.getpid).values()


def test_dask_resume_skips_chunks_on_disk(client: Any, base: Scenario, local: Any, tmp_path: Path) -> None:
    first = run_batch(base, _variants(), dask=client, chunk_size=CHUNK, out_dir=tmp_path)
    assert first.equals(local)
    chunks = sorted((tmp_path / "chunks").glob("chunk_*.csv"))
    assert len(chunks) == N_RUNS // CHUNK
    for p in chunks[1::2]:  # an interrupted run: every other chunk missing
        p.unlink()
    resumed = run_batch(base, _variants(), dask=client, chunk_size=CHUNK, out_dir=tmp_path)
    assert resumed.meta["stats"]["computed"] == len(chunks[1::2])
    assert resumed.meta["stats"]["reused"] == len(chunks) - len(chunks[1::2])
    assert resumed.equals(local)


def test_dask_address_string(client: Any, base: Scenario, local: Any) -> None:
    address = client.scheduler.address
    table = run_batch(base, _variants()[:CHUNK], dask=address, chunk_size=CHUNK)
    assert table.equals(local.select(slice(0, CHUNK)))
