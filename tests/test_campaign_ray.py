"""The Ray backend of campaigns (sitl_plant/campaign/runner.py): a local Ray instance and a
cluster reached by its address give the same rows as the local process pool; an address
where nothing listens is a one-line error, in seconds. Ray is installed by ``make test``
(the ``ray`` extra): without it these tests fail rather than skip."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from companion.config import ConfigError
from sitl_plant.campaign.runner import read_rows, run_campaign
from test_campaign_runner import SCENARIO, VARY, spec, without_wall_time

RAY_HEAD_START_S = 60.0  # a cold `ray start --head` takes about 3 s here; a slow CI machine more


def test_a_local_ray_instance_gives_the_rows_of_the_process_pool():
    import ray

    local = run_campaign(spec(), workers=1)
    on_ray = run_campaign(spec(), workers=2, backend="ray")
    assert without_wall_time(on_ray) == without_wall_time(local)
    assert not ray.is_initialized()  # the instance it started is stopped


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_cluster_by_address_gives_the_same_table(tmp_path):
    ray_cli = Path(sys.executable).with_name("ray")
    port = _free_port()
    head = subprocess.Popen([str(ray_cli), "start", "--head", "--port", str(port), "--num-cpus",
                             "2", "--include-dashboard=false", "--disable-usage-stats",
                             "--block"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + RAY_HEAD_START_S
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), 1.0).close()
                break
            except OSError:
                assert head.poll() is None and time.monotonic() < deadline, "no Ray head"
                time.sleep(0.5)
        campaign = tmp_path / "campaign.yaml"
        campaign.write_text(yaml.safe_dump({"scenario": SCENARIO, "runs": 4, "seed": 7,
                                            "vary": VARY}))
        out = tmp_path / "results.parquet"
        done = subprocess.run([sys.executable, "-m", "sitl_plant", "campaign", str(campaign),
                               "--backend", "ray", "--ray-address", f"127.0.0.1:{port}",
                               "-o", str(out), "--json"],
                              capture_output=True, text=True, timeout=600,
                              cwd=Path(__file__).resolve().parents[1])
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["ok"] == 4
    finally:
        os.killpg(head.pid, signal.SIGTERM)  # `ray start --block` stops its processes
        head.wait(timeout=120)
    local = run_campaign(spec(), workers=1)
    assert without_wall_time(read_rows(out)) == without_wall_time(local)


def test_an_address_with_no_ray_head_is_a_one_line_error():
    with pytest.raises(ConfigError, match=r"--ray-address 127\.0\.0\.1:\d+: no Ray head"):
        run_campaign(spec(), backend="ray", ray_address=f"127.0.0.1:{_free_port()}")
    with pytest.raises(ConfigError, match="backend: expected one of local, ray"):
        run_campaign(spec(), backend="dask")
