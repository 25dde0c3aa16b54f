"""The figures of an offline run accumulated block by block (numerics/run_summary.py): the same as
computed on all samples at once, whatever the blocks, with or without the samples kept."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.numerics import simulate
from gear_vibration_sim.numerics.channels import CHANNEL_INDEX
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.run_summary import IMPACT_SPAN_REVOLUTIONS, MESH_PHASE_BINS, RunSummary


def figures_at_once(columns, sample_rate, speed_rpm, teeth, cracked, transient_s):
    """The four figures written out on every settled sample at once (the autocorrelation on the
    last IMPACT_SPAN_REVOLUTIONS revolutions), as a reader of the module docstring would."""
    settled = columns[min(round(transient_s * sample_rate), len(columns) - 1):]
    column = {name: settled[:, index] for name, index in CHANNEL_INDEX.items()}
    delta = column["mesh_deflection_m"]
    figures = {"max_mesh_displacement_m": delta.max(),
               "max_abs_pinion_y_m": np.abs(column["pinion_y_m"]).max(),
               "rms_pinion_y_acc_m_s2": np.sqrt(np.mean(column["pinion_y_acc_m_s2"] ** 2)),
               "impact_period_s": 0.0}
    if cracked:
        mesh = 2 * math.pi / teeth
        bins = np.minimum((np.mod(column["pinion_angle_rad"], mesh) / mesh * MESH_PHASE_BINS)
                          .astype(int), MESH_PHASE_BINS - 1)
        means = (np.bincount(bins, delta, MESH_PHASE_BINS)
                 / np.maximum(np.bincount(bins, minlength=MESH_PHASE_BINS), 1))
        span = math.ceil(IMPACT_SPAN_REVOLUTIONS * 60 / speed_rpm * sample_rate)
        residual = (delta - means[bins])[-span:]
        residual = residual - residual.mean()
        lags = np.array([np.dot(residual[:residual.size - lag], residual[lag:])
                         for lag in range(residual.size // 2)])
        low = math.ceil(2 * 60 / (speed_rpm * teeth) * sample_rate)
        figures["impact_period_s"] = (low + np.argmax(lags[low:])) / sample_rate
    return figures


@pytest.mark.parametrize("speed_rpm, duration_revolutions, crack_mm", [
    (2400.0, 6, 1.5),           # the whole run analysed
    (4000.0, 40, 1.0),          # past the span: its last revolutions only
    (1300.0, 3, 0.0),           # healthy
])
def test_block_by_block_figures_are_those_of_all_samples_at_once(paper_pair, speed_rpm,
                                                                 duration_revolutions, crack_mm):
    crack = RootCrack.from_mm_deg(crack_mm, 50.0) if crack_mm else None
    engine = StreamingEngine(paper_pair, speed_rpm=speed_rpm, crack=crack, seed=4,
                             sample_rate_hz=10_000.0)
    result = simulate.run(engine, duration_revolutions * 60.0 / speed_rpm, block_samples=333)
    expected = figures_at_once(result.columns, result.sample_rate, speed_rpm,
                               paper_pair.pinion.teeth, crack is not None, result.transient_s)
    assert result.figures.keys() == expected.keys()
    for name, value in expected.items():
        assert result.figures[name] == pytest.approx(value, rel=1e-9), name
    if crack is not None:
        assert result.impact_period_s() == pytest.approx(60.0 / speed_rpm, rel=0.01)
    else:
        assert result.impact_period_s() == 0.0


def test_figures_do_not_depend_on_the_blocks_or_on_keeping_the_samples(paper_pair):
    def run(block_samples, keep):
        engine = StreamingEngine(paper_pair, speed_rpm=3100.0, crack=RootCrack.from_mm_deg(0.8, 40.0),
                                 seed=9, sample_rate_hz=8_000.0)
        return simulate.run(engine, 0.4, block_samples=block_samples, keep_samples=keep)

    reference = run(400, True)
    for other in (run(1, False), run(977, False), run(10_000, True)):
        assert other.figures["impact_period_s"] == reference.figures["impact_period_s"]
        for name in ("max_mesh_displacement_m", "max_abs_pinion_y_m"):
            assert other.figures[name] == reference.figures[name]
        assert other.figures["rms_pinion_y_acc_m_s2"] == pytest.approx(
            reference.figures["rms_pinion_y_acc_m_s2"], rel=1e-12)
    lean = run(400, False)
    assert lean.columns.shape == (0, reference.columns.shape[1]) and lean.samples == 3200
    assert lean.as_dict() | {"wall_s": 0, "realtime_factor": 0} == \
        reference.as_dict() | {"wall_s": 0, "realtime_factor": 0}
    with pytest.raises(ValueError, match="kept no samples"):
        lean.plot()


def test_a_run_within_the_transient_reports_its_last_sample(paper_pair):
    engine = StreamingEngine(paper_pair, seed=1)
    result = simulate.run(engine, 0.002, transient_s=0.01)
    last = result.columns[-1]
    assert result.figures == {
        "max_mesh_displacement_m": last[CHANNEL_INDEX["mesh_deflection_m"]],
        "max_abs_pinion_y_m": abs(last[CHANNEL_INDEX["pinion_y_m"]]),
        "rms_pinion_y_acc_m_s2": abs(last[CHANNEL_INDEX["pinion_y_acc_m_s2"]]),
        "impact_period_s": 0.0}


def test_an_empty_summary_is_refused():
    summary = RunSummary(sample_rate=1000.0, speed_rpm=600.0, pinion_teeth=20, cracked=True,
                         transient_s=0.0)
    summary.add(np.empty((0, len(CHANNEL_INDEX))))
    with pytest.raises(ValueError, match="no samples"):
        summary.as_dict()
