"""``gear-sim simulate`` run as a user runs it, in a subprocess."""

from __future__ import annotations

import json

import pytest
from cli_harness import gear_sim


def test_json_summary_healthy_and_cracked(tmp_path):
    healthy = json.loads(gear_sim("simulate", "--duration-s", "0.15", "--json").stdout)
    for key in ("max_mesh_displacement_m", "max_abs_pinion_y_m", "impact_period_s", "steps", "wall_s",
                "realtime_factor"):
        assert key in healthy
    assert healthy["impact_period_s"] == 0.0
    assert healthy["max_mesh_displacement_m"] == pytest.approx(1.25e-7, rel=0.05)
    assert healthy["steps"] >= 0.15 * 200e3
    png = tmp_path / "response.png"
    cracked = json.loads(gear_sim("simulate", "--duration-s", "0.15", "--crack-depth-mm", "2",
                                  "--speed-rpm", "1200", "--plot", str(png), "--json").stdout)
    assert cracked["impact_period_s"] == pytest.approx(0.05, rel=0.01)
    # A 2 mm crack raises the peak by about 16 % (1.166 in the raw model response, 1.161 at the
    # default output without noise); the margin is for the random noise of both runs.
    assert cracked["max_mesh_displacement_m"] > 1.1 * healthy["max_mesh_displacement_m"]
    assert cracked["parameters"]["speed_rpm"] == 1200.0
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, message", [
    (["--torque-Nm", "-1"], "torque_Nm = -1.0 is out of range"),
    (["--speed-rpm", "0"], "speed_rpm = 0.0 is out of range"),
    (["--sample-rate-hz", "1e6"], "sample_rate_hz = 1000000.0 is out of range"),
    (["--duration-s", "nan"], "duration_s = nan"),
    (["--crack-depth-mm", "2.5"], "crack_depth_mm = 2.5"),
    (["--torque-band-fraction", "2"], "torque_band_fraction = 2.0 is out of range"),
    (["--speed-wander-time-s", "0"], "speed_wander_time_s = 0.0 is out of range"),
])
def test_bad_input_is_a_clear_error(args, message):
    result = gear_sim("simulate", "--duration-s", "0.01", *args, check=False)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr


def test_out_writes_the_live_nodes_messages(tmp_path):
    from rosbags.highlevel import AnyReader

    out = tmp_path / "run.mcap"
    gear_sim("simulate", "--duration-s", "0.5", "--crack-depth-mm", "1", "--out", str(out))
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/vibration/block"] == 10          # 0.5 s in 50 ms blocks
        assert counts["/tach"] == 20                      # one pulse per revolution, 2400 rpm
        assert "/dashboard/levels/mesh_deflection_m" in counts and "/diagnostics" in counts
    existing = gear_sim("simulate", "--duration-s", "0.1", "--out", str(out), check=False)
    assert existing.returncode == 2 and "Traceback" not in existing.stderr


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_out_compresses_its_chunks_on_request(tmp_path, compression):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    plain, packed = tmp_path / "plain.mcap", tmp_path / f"{compression}.mcap"
    gear_sim("simulate", "--duration-s", "0.3", "--seed", "5", "--out", str(plain))
    gear_sim("simulate", "--duration-s", "0.3", "--seed", "5", "--out", str(packed), "--compression", compression)
    for path, expected in ((plain, ""), (packed, compression)):
        with open(path, "rb") as stream:
            assert {i.compression for i in make_reader(stream).get_summary().chunk_indexes} == {expected}
    contents = []
    for path in (plain, packed):
        # Every message at its time, byte for byte (read by rosbags).
        with AnyReader([path]) as reader:
            contents.append([(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()])
    assert contents[0] == contents[1]


def test_operating_profile_options_vary_the_speed_and_are_reported():
    steady = json.loads(gear_sim("simulate", "--duration-s", "0.3", "--noise-std", "0", "--json").stdout)
    varied = json.loads(gear_sim("simulate", "--duration-s", "0.3", "--noise-std", "0", "--json",
                                 "--speed-wander-fraction", "0.02", "--speed-wander-time-s", "0.05",
                                 "--torque-band-fraction", "0.1", "--torque-time-s", "0.05").stdout)
    assert varied["parameters"]["speed_wander_fraction"] == 0.02
    assert varied["parameters"]["torque_band_fraction"] == 0.1
    assert steady["parameters"]["speed_wander_fraction"] == 0.0
    assert varied["rms_pinion_y_acc_m_s2"] != steady["rms_pinion_y_acc_m_s2"]


def test_seed_is_random_unless_given_and_always_reported():
    """As the node's: a run not given a seed draws one and reports it; the same seed repeats the run."""
    first, second = (json.loads(gear_sim("simulate", "--duration-s", "0.05", "--json").stdout)
                     for _ in range(2))
    assert first["parameters"]["seed"] != second["parameters"]["seed"]
    again = json.loads(gear_sim("simulate", "--duration-s", "0.05", "--json", "--seed",
                                str(first["parameters"]["seed"])).stdout)
    assert again["rms_pinion_y_acc_m_s2"] == first["rms_pinion_y_acc_m_s2"]
    assert again["parameters"]["seed"] == first["parameters"]["seed"]


def _messages(path):
    """Every message of ``path`` as the ``mcap`` package reads it: topic, log and publish time
    and the CDR bytes."""
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        return [(channel.topic, message.log_time, message.publish_time, message.data)
                for _, channel, message in make_reader(stream).iter_messages(log_time_order=False)]


def test_out_holds_what_the_run_writer_writes_block_by_block(tmp_path, paper_pair):
    """The file of ``--out`` holds the messages of a :class:`McapRunWriter` called after each
    block of an engine built here with the same settings: in the same order, at the same times,
    with the same bytes (read back with the ``mcap`` package)."""
    from gear_vibration_sim.messages.run_writer import McapRunWriter
    from gear_vibration_sim.model.crack import RootCrack
    from gear_vibration_sim.numerics import simulate
    from gear_vibration_sim.numerics.engine import StreamingEngine
    from gear_vibration_sim.numerics.operating import OperatingProfile

    out, reference = tmp_path / "run.mcap", tmp_path / "reference.mcap"
    gear_sim("simulate", "--duration-s", "2.5", "--seed", "11", "--crack-depth-mm", "1.5",
             "--speed-wander-fraction", "0.05", "--frame-id", "gb3", "--out", str(out))
    engine = StreamingEngine(paper_pair, crack=RootCrack.from_mm_deg(1.5, 50.0, 0), seed=11,
                             profile=OperatingProfile(speed_wander_fraction=0.05))
    with McapRunWriter(reference, engine, frame_id="gb3") as writer:
        simulate.run(engine, 2.5, on_block=writer.write_block)
    written, expected = _messages(out), _messages(reference)
    assert len(written) == len(expected) > 100
    assert [m[0] for m in written] == [m[0] for m in expected]
    for got, want in zip(written, expected):
        assert got == want, got[:3]


def test_out_of_the_same_run_is_the_same_file_byte_for_byte(tmp_path):
    """Every message is encoded with its CDR padding zeroed (rclpy leaves it uninitialised, and
    numpy's ``full`` leaves the gaps of a structured dtype so), so a run is one file."""
    paths = [tmp_path / f"run{k}.mcap" for k in range(2)]
    for path in paths:
        gear_sim("simulate", "--duration-s", "1.2", "--seed", "5", "--crack-depth-mm", "1.0",
                 "--speed-rpm", "1700", "--out", str(path))
    assert paths[0].read_bytes() == paths[1].read_bytes()
