"""``litebot eval --backend dask`` on a real Dask cluster: a LocalCluster of two worker processes
on 127.0.0.1 whose working directory is not the checkout, driven by the command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")  # pinned in environment.txt; make test installs it

ROOT = Path(__file__).resolve().parents[1]

CLUSTER = """
    import sys, time
    from distributed import LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    print(cluster.scheduler_address, flush=True)
    sys.stdin.read()            # until the test closes our stdin
    cluster.close()
"""


@pytest.fixture
def cluster(tmp_path):
    """A scheduler address; the workers start (and stay) in ``tmp_path/elsewhere``."""
    here = tmp_path / "elsewhere"
    here.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(CLUSTER)], cwd=here, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        address = proc.stdout.readline().strip()
        assert address.startswith("tcp://127.0.0.1:"), address
        yield address
    finally:
        proc.stdin.close()
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_two_trials_run_on_a_local_dask_cluster_started_elsewhere(cluster, tmp_path):
    out = tmp_path / "out"
    # the suite and --demos are relative to the checkout, where the command runs
    done = subprocess.run([sys.executable, "-m", "litebot.cli", "eval", "--suite", "data/suites/thesis.json",
                           "--limit", "2", "--jobs", "2", "--backend", "dask", "--scheduler", cluster,
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    assert results["machine"]["backend"] == "dask"
    assert (out / "success.png").read_bytes()[:4] == b"\x89PNG"  # the command draws Figure 4.6
    trials = results["runs"][0]["trials"]
    assert [t["id"] for t in trials] == ["lego-1", "lego-2"]
    assert all(t["status"] != "crashed" for t in trials), [t["failure"] for t in trials]
    assert all(t["success"] for t in trials), [t["failure"] for t in trials]
    # the workers ran them, from their own folder (where a relative data/demos is not)
    with distributed.Client(cluster) as client:
        cwds = set(client.run(os.getcwd).values())
        ran = client.run_on_scheduler(lambda dask_scheduler: {
            name: sum(prefix.state_counts.values()) for name, prefix in dask_scheduler.task_prefixes.items()})
    assert cwds == {str(tmp_path / "elsewhere")}
    assert not (tmp_path / "elsewhere" / "data").exists()
    assert sum(ran.values()) >= 2, ran
