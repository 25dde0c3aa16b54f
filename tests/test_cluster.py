"""Generation and scoring on a Dask cluster (a local one: scheduler and two worker processes)
give what local processes give."""

from __future__ import annotations

import json

import pytest
from mcap_ros2.reader import read_ros2_messages

from gear_monitor.cli.main import main as monitor_main
from gear_vibration_sim.cli.main import main as sim_main
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.messages.scenario_run import generate
from gear_vibration_sim.numerics.scenario import parse_scenario
from gear_vibration_sim.parallel import worker_pool

distributed = pytest.importorskip("distributed")

SCENARIO = {"runs": [
    {"name": "healthy", "duration_s": 3.0, "seeds": [1]},
    {"name": "cracked", "duration_s": 3.0, "seeds": [2], "crack": [{"time_s": 2.0, "depth_mm": 2.0}]},
]}


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as local:
        yield local.scheduler_address


def _messages(path):
    return [(m.channel.topic, m.log_time_ns, bytes(m.ros_msg.data) if m.channel.topic.endswith("block") else None)
            for m in read_ros2_messages(str(path))]


def test_a_suite_made_on_the_cluster_is_the_suite_made_locally(cluster, tmp_path, capsys):
    specs = parse_scenario(SCENARIO)
    local = generate(specs, tmp_path / "local", jobs=2).parent
    (tmp_path / "s.yaml").write_text(json.dumps(SCENARIO), encoding="utf-8")
    assert sim_main(["scenario", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "cluster"),
                     "--scheduler", cluster]) == 0
    remote = tmp_path / "cluster"
    assert (remote / "index.json").read_text() == (local / "index.json").read_text()
    for spec in specs:
        # Block bytes and log times, read back with an independent reader.
        assert _messages(remote / spec.file_name) == _messages(local / spec.file_name)
    capsys.readouterr()
    spec = "gear_monitor.scoring.detectors:RmsDetector"
    summaries = []
    for extra in (["--jobs", "2"], ["--scheduler", cluster]):
        assert monitor_main(["score", str(remote), "--detector", spec, "--json", *extra]) == 0
        summaries.append(json.loads(capsys.readouterr().out))
    assert summaries[0] == summaries[1] and summaries[0]["recordings"] == 2


def test_an_unreachable_scheduler_is_one_clear_error():
    with pytest.raises(ParameterError, match="--scheduler"):
        with worker_pool(scheduler="tcp://127.0.0.1:9"):
            pass
