"""Ground truth in offline recordings: ``sim/truth`` says what the engine did, read back with an
independent reader (mcap-ros2-support)."""

from __future__ import annotations

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from gear_vibration_sim.bag.indexed import recorded_messages
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.run_writer import McapRunWriter
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ

RATE = DEFAULT_SAMPLE_RATE_HZ
BLOCK = round(0.05 * RATE)
START_NS = 1_000_000_000_000
SEED = 21
CHANGE_BLOCK = 14                 # the crack appears at the first sample of this block
NOISE_BLOCK = 22                  # and the noise level changes here
CRACK = RootCrack.from_mm_deg(1.5, 45.0, 3)


def _run(engine, blocks, on_block=lambda block: None):
    """Blocks of ``engine``, cracked before block CHANGE_BLOCK, the noise changed before block NOISE_BLOCK."""
    out = []
    for k in range(blocks):
        if k == CHANGE_BLOCK:
            engine.set_crack(CRACK)
        if k == NOISE_BLOCK:
            engine.set_noise(0.2)
        out.append(engine.advance(BLOCK))
        on_block(out[-1])
    return out


@pytest.fixture(scope="module")
def recording(paper_pair, tmp_path_factory):
    path = tmp_path_factory.mktemp("truth") / "run.mcap"
    engine = StreamingEngine(paper_pair, seed=SEED)
    with McapRunWriter(path, engine, frame_id="gb9", namespace="/gb9", start_stamp_ns=START_NS) as writer:
        _run(engine, 24, writer.write_block)                  # 1.2 s
    truths = [(m.log_time_ns, m.ros_msg) for m in read_ros2_messages(str(path), topics=["/gb9/sim/truth"])]
    return path, truths


def _values(msg):
    status, = msg.status
    return {kv.key: kv.value for kv in status.values}


def test_truth_is_published_at_the_start_at_every_change_and_once_a_second(recording):
    _, truths = recording
    change_ns = START_NS + CHANGE_BLOCK * BLOCK * 10**9 // round(RATE)
    noise_ns = START_NS + NOISE_BLOCK * BLOCK * 10**9 // round(RATE)
    assert [t for t, _ in truths] == [START_NS, change_ns, START_NS + 10**9, noise_ns]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in truths]
    # The repeat at 1 s keeps the stamp of the change it repeats.
    assert stamps == [START_NS, change_ns, change_ns, noise_ns]
    first, cracked, repeat, noisier = (_values(m) for _, m in truths)
    assert first == {"crack_depth_mm": "0", "crack_angle_deg": "0", "cracked_tooth": "-1",
                     "speed_rpm": "2400", "torque_Nm": first["torque_Nm"], "noise_std": first["noise_std"],
                     "seed": str(SEED), "sample_index": "0"}
    assert (cracked["crack_depth_mm"], cracked["crack_angle_deg"], cracked["cracked_tooth"]) == ("1.5", "45", "3")
    assert cracked["sample_index"] == str(CHANGE_BLOCK * BLOCK) and repeat == cracked
    assert noisier["noise_std"] == "0.2" and noisier["sample_index"] == str(NOISE_BLOCK * BLOCK)
    assert truths[0][1].status[0].hardware_id == "gb9"


def test_the_truth_is_what_the_engine_did(paper_pair, recording):
    """An engine cracked at the sample the truth names gives the recorded blocks; one cracked a
    block later does not."""
    path, truths = recording
    at = int(_values(truths[1][1])["sample_index"])
    assert at % BLOCK == 0
    samples = np.concatenate([decode_block(payload).samples
                              for _, payload in recorded_messages(path, ["/gb9/vibration/block"])])
    blocks = _run(StreamingEngine(paper_pair, seed=SEED), 24)
    twin = np.concatenate([b.columns for b in blocks])
    np.testing.assert_array_equal(samples, twin)
    # Healthy up to the named sample, different from a healthy run from it on.
    healthy = StreamingEngine(paper_pair, seed=SEED).advance(at + BLOCK).columns
    np.testing.assert_array_equal(samples[:at], healthy[:at])
    assert not np.array_equal(samples[at:at + BLOCK], healthy[at:])
