"""Scale-out on a real multi-node Ray cluster, and Ray's token authentication.

The cluster is three Ray nodes on this machine (``ray.cluster_utils.Cluster``): a head with no
CPUs, as a head that runs only the driver and the replay service would be, and two worker
nodes for the actors. Each node is its own raylet with its own worker processes, so removing
one is what a lost machine looks like to the run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from looking.training.logger import read_metrics

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.xdist_group("ray")  # with test_distributed's: one Ray test at a time (conftest.py)
from ray.cluster_utils import Cluster  # noqa: E402

from test_distributed import _acting_actor_pid, _assert_no_ray_left, _ray_pids  # noqa: E402

SRC = Path(__file__).resolve().parents[1] / "src" / "looking"


def _ppid(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def _node_of(cluster: Cluster, pid: int):
    """The cluster node whose raylet started worker process ``pid``."""
    parent = _ppid(pid)
    for node in cluster.worker_nodes:
        if any(p.process.pid == parent for p in node.all_processes.get("raylet", [])):
            return node
    raise AssertionError(f"worker {pid} (parent {parent}) is on no worker node")


def test_a_run_survives_the_loss_of_a_worker_node(tmp_path):
    before = _ray_pids()
    # The GCS declares a node dead after missed health checks: Ray's defaults (a check every 3 s,
    # 5 misses) leave the run a single actor for 15 s or more; checks every 0.5 s let the run
    # (and so the test) be half as long with the same margin after the restart.
    health = {"health_check_initial_delay_ms": 1000, "health_check_period_ms": 500, "health_check_failure_threshold": 3}
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False, "_system_config": health})
    try:
        for _ in range(2):
            cluster.add_node(num_cpus=2)
        cluster.wait_for_nodes()
        run = tmp_path / "run"
        cmd = [sys.executable, "-m", "looking.cli", "train", "--preset", "smoke", "--no-progress", "--actors", "2"]
        cmd += ["--ray-address", cluster.address, "--total-env-steps", "1200", "--run-dir", str(run)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            victim = _acting_actor_pid(run, proc, timeout=180)
            lost = _node_of(cluster, victim)
            cluster.remove_node(lost)  # its raylet and every worker on it die, as with a lost machine
            out, err = proc.communicate(timeout=300)
        finally:
            proc.kill()
        assert proc.returncode == 0, err[-3000:]
        summary = json.loads((run / "summary.json").read_text())
        assert summary["env_steps"] >= 1200 and summary["actor_restarts"] >= 1
        restarted = [r for r in read_metrics(run) if r["kind"] == "actor" and r["incarnation"] >= 1]
        assert restarted and all(r["pid"] != victim for r in restarted)
    finally:
        cluster.shutdown()
    _assert_no_ray_left(before)


def _start_project_ray() -> tuple[subprocess.Popen, str]:
    """A Ray started by the project's own code (looking.training.distributed.init_ray), held open."""
    code = (
        "import ray, sys, time\n"
        "from looking.training.distributed import init_ray\n"
        "init_ray(None, num_cpus=1)\n"
        "print(ray.get_runtime_context().gcs_address, flush=True)\n"
        "sys.stdin.read()\n"  # until the test closes our stdin
        "ray.shutdown()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    address = proc.stdout.readline().strip()
    assert address, proc.stderr.read()[-2000:]
    return proc, address


def _connect(address: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    code = f"import ray\nray.init(address={address!r}, log_to_driver=False)\nprint('connected', ray.cluster_resources().get('CPU'))\n"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)


def test_a_client_without_the_token_is_refused_by_a_ray_the_project_started(tmp_path):
    before = _ray_pids()
    proc, address = _start_project_ray()
    try:
        with_token = _connect(address, dict(os.environ))
        assert with_token.returncode == 0 and "connected" in with_token.stdout, with_token.stderr[-2000:]
        stranger = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")}
        stranger["HOME"] = str(tmp_path)  # no ~/.ray/auth_token
        refused = _connect(address, stranger)
        assert refused.returncode != 0 and "connected" not in refused.stdout
        assert "auth" in refused.stderr.lower() or "token" in refused.stderr.lower(), refused.stderr[-2000:]
        wrong = {**stranger, "RAY_AUTH_TOKEN": "0" * 64}
        assert _connect(address, wrong).returncode != 0
    finally:
        proc.communicate(input="", timeout=120)
    _assert_no_ray_left(before)
