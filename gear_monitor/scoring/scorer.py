"""Score a detector against the ground truth of simulated recordings.

Each recording's truth is its ``sim/truth`` topic (see docs/ros_interface.md): the crack depth in
force from each stamp on. The detector (:mod:`.detectors`) is run block by block over the
recording and its decisions are judged by the truth at their ``time_s``:

* a **crack episode** is a stretch of one crack grade: the depth binned to the nearest of
  :data:`GRADES_MM` (0.5, 1.0, 1.5, 2.0 mm), from the stamp the truth enters the grade (the
  onset) to the next change of grade or the end of the recording. It is detected at WARN by the
  first decision of level warn or error in it, at ERROR by the first of level error; the delay
  is that decision's ``time_s`` minus the onset. The probability of detection (POD) of a grade is
  the fraction of its episodes detected.
* **healthy running** is the time the truth's depth is 0; every warn or error decision in it is
  a false alarm (``false_alarms_per_hour``), and so is every rise from ok to warn or error
  (``false_alarm_onsets_per_hour``: the alarms an operator would see).
* the **AUC** of a grade is the area under the ROC curve of the decisions' scores, the threshold
  swept: the probability that a decision in an episode of the grade scores higher than one in
  healthy running (ties count half; the Mann-Whitney form, Hanley & McNeil 1982). It judges the
  score, not the levels. The same for each of the detector's indicators
  (``Decision.indicators``): ``auc_by_indicator``, and the ROC curves of :meth:`SuiteScore.roc`
  and :meth:`SuiteScore.plot`.
* the **severity error** of a grade: for detectors that estimate the grade (``Decision.severity``
  on Ren et al.'s scale, grade 1-4 = the ``GRADES_MM`` depths at 50 deg, as the monitor's
  severity), the mean of (estimate - true grade) and of its absolute value over every decision
  in the grade's episodes.

Reading: the truth and the blocks are cut out of their chunks through the message indexes
(:func:`gear_vibration_sim.bag.indexed.recorded_messages`), blocks decoded from their CDR bytes
(:func:`gear_vibration_sim.messages.block_cdr.decode_block`), as :mod:`gear_monitor.offline.analysis` does.
"""

from __future__ import annotations

import bisect
import math
import os
import statistics
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message

from gear_monitor.messages.status import reported_operating_point
from gear_monitor.offline.analysis import RecordingError, find_block_topic
from gear_vibration_sim.bag.indexed import recorded_messages
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.topics import DIAGNOSTICS_TOPIC
from gear_vibration_sim.parallel import worker_pool

from .detectors import Decision, Detector, StreamInfo, block_times_s, load_detector
from .roc import auc, roc_curve
from .truth import GRADES_MM, TruthChange, TruthError, grade_mm, read_truth

_S_PER_HOUR = 3600.0


@dataclass
class Episode:
    """One stretch of one crack grade, and what the detector said in it."""

    grade_mm: float
    depth_mm: float
    onset_s: float
    end_s: float
    first_warn_s: float | None = None
    first_error_s: float | None = None
    score_at_warn: float | None = None
    score_at_error: float | None = None
    severity_at_warn: float | None = None
    severity_at_error: float | None = None
    scores: list[float] = field(default_factory=list)
    severities: list[float] = field(default_factory=list)
    indicator_scores: dict[str, list[float]] = field(default_factory=dict)

    def take(self, decision: Decision) -> None:
        if math.isfinite(decision.score):
            self.scores.append(decision.score)
        _collect(self.indicator_scores, decision)
        if decision.severity is not None:
            self.severities.append(decision.severity)
        if decision.rank >= 1 and self.first_warn_s is None:
            self.first_warn_s, self.score_at_warn = decision.time_s, decision.score
            self.severity_at_warn = decision.severity
        if decision.rank == 2 and self.first_error_s is None:
            self.first_error_s, self.score_at_error = decision.time_s, decision.score
            self.severity_at_error = decision.severity


def _collect(into: dict[str, list[float]], decision: Decision) -> None:
    """Append the finite indicator scores of ``decision`` to ``into``, by name."""
    for name, value in (decision.indicators or {}).items():
        if math.isfinite(value):
            into.setdefault(name, []).append(float(value))


@dataclass
class RecordingScore:
    """One recording: its crack episodes, its healthy time and false alarms."""

    recording: str
    duration_s: float
    healthy_s: float
    decisions: int
    false_alarms: int
    false_alarm_onsets: int
    episodes: list[Episode] = field(default_factory=list)
    #: Finite scores of the decisions in healthy running, overall and by indicator.
    healthy_scores: list[float] = field(default_factory=list)
    healthy_indicator_scores: dict[str, list[float]] = field(default_factory=dict)


def _segments(truth: list[TruthChange], end_s: float) -> list[tuple[float, float, float, float]]:
    """``(start_s, end_s, grade_mm, depth_mm)`` of each stretch of one grade."""
    segments: list[list[float]] = []
    for k, change in enumerate(truth):
        stop = truth[k + 1].time_s if k + 1 < len(truth) else end_s
        grade = grade_mm(change.depth_mm)
        if segments and segments[-1][2] == grade:
            segments[-1][1] = stop
        else:
            segments.append([change.time_s, stop, grade, change.depth_mm])
    return [tuple(s) for s in segments if s[1] > s[0]]


def score_recording(path: str | os.PathLike, detector: Detector) -> RecordingScore:
    """Run ``detector`` over one recording and judge its decisions by the recording's truth.

    Raises
    ------
    TruthError
        No ground truth in the recording.
    RecordingError
        No (single) block topic, or no blocks.
    """
    _, truth = read_truth(path)
    with BagReader(path) as reader:
        topic = find_block_topic(reader)
        follows = hasattr(detector, "on_operating_point") and DIAGNOSTICS_TOPIC in reader.topics
    decisions: list[Decision] = []
    start_s = end_s = math.nan
    early: list[DiagnosticArray] = []          # statuses before the first block (gearbox unknown)
    gearbox = ""

    def report(status: DiagnosticArray) -> None:
        point = reported_operating_point(status, gearbox)
        if point is not None:
            detector.on_operating_point(point.speed_rpm, point.torque_Nm)

    for name, payload in recorded_messages(path, [topic] + ([DIAGNOSTICS_TOPIC] if follows else [])):
        if name == DIAGNOSTICS_TOPIC:
            status = deserialize_message(payload, DiagnosticArray)
            if math.isnan(start_s):
                early.append(status)
            else:
                report(status)
            continue
        block = decode_block(payload)
        times = block_times_s(block)
        if math.isnan(start_s):
            start_s = float(times[0])
            rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else math.nan
            first = truth[0].values
            gearbox = block.frame_id
            detector.reset(StreamInfo(os.fspath(path), block.frame_id, float(rate),
                                      float(first["speed_rpm"]), float(first["torque_Nm"])))
            for status in early:
                report(status)
        decision = detector.update(block)
        if decision is not None:
            decisions.append(decision)
        end_s = float(times[-1])
    if math.isnan(start_s):
        raise RecordingError(f"{path}: {topic} holds no blocks")
    return judge(os.fspath(path), truth, decisions, start_s, end_s)


def judge(recording: str, truth: list[TruthChange], decisions: list[Decision], start_s: float,
          end_s: float) -> RecordingScore:
    """Judge a detector's ``decisions`` on one recording by its ``truth`` (see the module
    docstring); ``start_s, end_s``: stream times of the recording's first and last sample."""
    decisions = sorted(decisions, key=lambda d: d.time_s)
    segments = _segments(truth, end_s)
    starts = [s[0] for s in segments]
    episodes = {k: Episode(grade, depth, start, stop)
                for k, (start, stop, grade, depth) in enumerate(segments) if grade > 0}
    false_alarms = onsets = 0
    healthy_scores: list[float] = []
    healthy_indicator_scores: dict[str, list[float]] = {}
    previous_rank = 0
    for decision in decisions:
        k = bisect.bisect_right(starts, decision.time_s) - 1
        if k < 0:
            continue            # before the first truth: not judged
        if k in episodes:
            episodes[k].take(decision)
        else:
            if math.isfinite(decision.score):
                healthy_scores.append(decision.score)
            _collect(healthy_indicator_scores, decision)
            if decision.rank >= 1:
                false_alarms += 1
                onsets += previous_rank == 0
        previous_rank = decision.rank
    healthy_s = sum(stop - start for start, stop, grade, _ in segments if grade == 0)
    return RecordingScore(recording, end_s - start_s, healthy_s, len(decisions), false_alarms,
                          onsets, list(episodes.values()), healthy_scores, healthy_indicator_scores)


def stream_span_s(path: str | os.PathLike) -> tuple[str, float, float]:
    """(block topic, stream time of the first sample, of the last) of a recording."""
    with BagReader(path) as reader:
        topic = find_block_topic(reader)
    first = last = None
    for _, payload in recorded_messages(path, [topic]):
        first = payload if first is None else first
        last = payload
    if first is None:
        raise RecordingError(f"{path}: {topic} holds no blocks")
    # Only the first and the last block are decoded: the span is all that is asked.
    return topic, float(block_times_s(decode_block(first))[0]), float(block_times_s(decode_block(last))[-1])


def _stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "median": None, "max": None}
    return {"mean": statistics.fmean(values), "median": statistics.median(values), "max": max(values)}


def _indicator_names(scores: list[RecordingScore]) -> list[str]:
    names: dict[str, None] = {}
    for s in scores:
        names.update(dict.fromkeys(s.healthy_indicator_scores))
        for e in s.episodes:
            names.update(dict.fromkeys(e.indicator_scores))
    return list(names)


def _grade_scores(scores: list[RecordingScore], grade: float, indicator: str | None
                  ) -> tuple[list[float], list[float]]:
    """(scores in the grade's episodes, scores in healthy running) of the detector's score
    (``indicator=None``) or of one indicator."""
    episodes = [e for s in scores for e in s.episodes if e.grade_mm == grade]
    if indicator is None:
        return [x for e in episodes for x in e.scores], [x for s in scores for x in s.healthy_scores]
    return ([x for e in episodes for x in e.indicator_scores.get(indicator, [])],
            [x for s in scores for x in s.healthy_indicator_scores.get(indicator, [])])


def summarize(scores: Iterable[RecordingScore]) -> dict[str, Any]:
    """The suite's figures: per grade POD and delays at WARN and ERROR, the score and severity
    at detection; false alarms per hour of healthy running. JSON-ready (``None`` for none)."""
    scores = list(scores)
    healthy_h = sum(s.healthy_s for s in scores) / _S_PER_HOUR
    grades = []
    for grade in GRADES_MM:
        episodes = [e for s in scores for e in s.episodes if e.grade_mm == grade]
        if not episodes:
            continue
        row: dict[str, Any] = {"grade_mm": grade, "episodes": len(episodes),
                               "auc": auc(*_grade_scores(scores, grade, None)),
                               "auc_by_indicator": {name: auc(*_grade_scores(scores, grade, name))
                                                    for name in _indicator_names(scores)}}
        for level in ("warn", "error"):
            detected = [e for e in episodes if getattr(e, f"first_{level}_s") is not None]
            row[f"pod_{level}"] = len(detected) / len(episodes)
            row[f"delay_{level}_s"] = _stats([getattr(e, f"first_{level}_s") - e.onset_s for e in detected])
            scored = [getattr(e, f"score_at_{level}") for e in detected]
            scored = [x for x in scored if x is not None and math.isfinite(x)]
            row[f"score_at_{level}"] = statistics.fmean(scored) if scored else None
            graded = [getattr(e, f"severity_at_{level}") for e in detected]
            graded = [x for x in graded if x is not None]
            row[f"severity_at_{level}"] = statistics.fmean(graded) if graded else None
        errors = [x - (GRADES_MM.index(grade) + 1) for e in episodes for x in e.severities]
        row["severity_error"] = statistics.fmean(errors) if errors else None
        row["severity_abs_error"] = statistics.fmean(abs(x) for x in errors) if errors else None
        grades.append(row)
    false_alarms = sum(s.false_alarms for s in scores)
    onsets = sum(s.false_alarm_onsets for s in scores)
    return _finite({
        "recordings": len(scores),
        "healthy_hours": healthy_h,
        "false_alarms": false_alarms,
        "false_alarms_per_hour": false_alarms / healthy_h if healthy_h > 0 else None,
        "false_alarm_onsets": onsets,
        "false_alarm_onsets_per_hour": onsets / healthy_h if healthy_h > 0 else None,
        "grades": grades,
        # Without the score lists: they are summarized by the AUC.
        "per_recording": [{key: value for key, value in asdict(s).items()
                           if key not in ("healthy_scores", "healthy_indicator_scores")}
                          | {"episodes": [{k: v for k, v in asdict(e).items()
                                           if k not in ("scores", "severities", "indicator_scores")}
                                          for e in s.episodes]} for s in scores],
    })


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float as None, for JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_finite(item) for item in value]
    return value


@dataclass(frozen=True)
class SuiteScore:
    """A detector's scores on the recordings of a suite."""

    recordings: tuple[RecordingScore, ...]

    def as_dict(self) -> dict[str, Any]:
        """The suite's figures (:func:`summarize`), JSON-ready."""
        return summarize(self.recordings)

    @property
    def grades_mm(self) -> list[float]:
        """The crack grades the suite holds episodes of."""
        present = {e.grade_mm for s in self.recordings for e in s.episodes}
        return [grade for grade in GRADES_MM if grade in present]

    @property
    def indicator_names(self) -> list[str]:
        """The indicators the detector reported (``Decision.indicators``)."""
        return _indicator_names(list(self.recordings))

    def roc(self, grade_mm: float, indicator: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """ROC curve (:func:`roc_curve`) of a grade against healthy running, for the detector's
        score (``indicator=None``) or one of its indicators.

        Raises
        ------
        TruthError
            If the grade has no scored decision, or healthy running none.
        """
        positive, negative = _grade_scores(list(self.recordings), grade_mm, indicator)
        if not positive or not negative:
            raise TruthError(f"no ROC for grade {grade_mm} mm"
                             + (f", indicator {indicator}" if indicator else "")
                             + f": {len(positive)} scores in its episodes, {len(negative)} healthy")
        return roc_curve(positive, negative)

    def plot(self, ax=None, grade_mm: float | None = None):
        """ROC curves: of the detector's score for every grade (``grade_mm=None``), or of every
        indicator for one grade. Returns the axes."""
        if ax is None:
            import matplotlib.pyplot as plt
            ax = plt.figure(figsize=(5, 4.5)).add_subplot()
        if grade_mm is None:
            curves = [(f"{grade:g} mm", grade, None) for grade in self.grades_mm]
            title = "detector score"
        else:
            curves = [("score", grade_mm, None)] + [(name, grade_mm, name) for name in self.indicator_names]
            title = f"grade {grade_mm:g} mm"
        for label, grade, indicator in curves:
            positive, negative = _grade_scores(list(self.recordings), grade, indicator)
            if not positive or not negative:
                continue                    # no ROC for it (see :meth:`roc`)
            fpr, tpr = roc_curve(positive, negative)
            ax.step(fpr, tpr, where="post", label=f"{label} (AUC {auc(positive, negative):.3f})")
        ax.plot([0, 1], [0, 1], color="0.7", linestyle=":", linewidth=0.8)
        ax.set(xlabel="false-positive rate (healthy decisions)", ylabel="true-positive rate",
               xlim=(0, 1), ylim=(0, 1.01), title=f"ROC, {title}")
        ax.legend(fontsize="x-small", loc="lower right")
        return ax


def score_suite(directory: str | os.PathLike, detector: Detector) -> SuiteScore:
    """:func:`score_recording` over every ``.mcap`` in ``directory``.

    Raises
    ------
    TruthError
        If the directory holds no ``.mcap``, or as :func:`score_recording`.
    """
    paths = sorted(Path(directory).glob("*.mcap"))
    if not paths:
        raise TruthError(f"{directory}: no .mcap recordings")
    return SuiteScore(tuple(score_recording(path, detector) for path in paths))


def _score_with(path: str, spec: str, options: dict[str, Any]) -> RecordingScore:
    return score_recording(path, load_detector(spec, options))


def score_suite_parallel(directory: str | os.PathLike, spec: str, options: dict[str, Any] | None = None,
                         *, jobs: int | None = None, scheduler: str | None = None) -> SuiteScore:
    """:func:`score_suite` with the detector ``spec`` (``module:Class``, made with ``options``,
    see :func:`~.detectors.load_detector`) on ``jobs`` processes, one recording each at a time
    (``None``: one per core); the figures are the same as in one process.

    Raises
    ------
    DetectorLoadError
        If ``spec`` does not make a detector (checked here before any process starts).
    TruthError
        As :func:`score_suite`.
    """
    load_detector(spec, options)
    paths = sorted(Path(directory).glob("*.mcap"))
    if not paths:
        raise TruthError(f"{directory}: no .mcap recordings")
    with worker_pool(jobs, scheduler) as pool:
        scores = list(pool.map(_score_with, [os.fspath(p) for p in paths], [spec] * len(paths),
                               [options or {}] * len(paths)))
    return SuiteScore(tuple(scores))


def report_text(summary: dict[str, Any], detector_name: str) -> str:
    """A table a person reads at a glance."""
    def number(value: Any, fmt: str) -> str:
        return "-" if value is None else format(value, fmt)

    lines = [f"{detector_name}: {summary['recordings']} recordings, "
             f"{summary['healthy_hours'] * _S_PER_HOUR:.1f} s healthy",
             "grade_mm  episodes  POD_warn  delay_warn_s  POD_error  delay_error_s  score@warn  "
             "severity@warn    AUC  severity_err"]
    for row in summary["grades"]:
        lines.append(f"{row['grade_mm']:8.1f}  {row['episodes']:8d}  {row['pod_warn']:8.2f}  "
                     f"{number(row['delay_warn_s']['median'], '12.3f'):>12}  {row['pod_error']:9.2f}  "
                     f"{number(row['delay_error_s']['median'], '13.3f'):>13}  "
                     f"{number(row['score_at_warn'], '10.3g'):>10}  {number(row['severity_at_warn'], '13.2f'):>13}  "
                     f"{number(row['auc'], '5.3f'):>5}  {number(row['severity_error'], '+12.2f'):>12}")
    lines.append(f"false alarms: {summary['false_alarms']} decisions "
                 f"({number(summary['false_alarms_per_hour'], '.3g')} /h), "
                 f"{summary['false_alarm_onsets']} onsets "
                 f"({number(summary['false_alarm_onsets_per_hour'], '.3g')} /h of healthy running)")
    names = sorted({name for row in summary["grades"] for name in row["auc_by_indicator"]})
    if names:
        lines.append("AUC per indicator: grade_mm  " + "  ".join(f"{name:>8}" for name in names))
        for row in summary["grades"]:
            lines.append(f"{'':19}{row['grade_mm']:8.1f}  " + "  ".join(
                f"{number(row['auc_by_indicator'].get(name), '8.3f'):>8}" for name in names))
    lines.append("(delays: median over the detected episodes, s from the truth onset)")
    return "\n".join(lines)
