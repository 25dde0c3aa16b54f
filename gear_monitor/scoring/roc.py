"""ROC curve and its area for a detector's scores: decisions in crack episodes (positives)
against decisions in healthy running (negatives), the threshold swept. The area is the
Mann-Whitney form (Hanley & McNeil 1982, "The meaning and use of the area under a receiver
operating characteristic (ROC) curve", Radiology 143(1)): the probability that a positive scores
above a negative, ties counting half.
"""

from __future__ import annotations

import numpy as np


def auc(positive: list[float], negative: list[float]) -> float | None:
    """P(a positive scores above a negative) + P(tie) / 2; ``None`` if either is empty."""
    if not positive or not negative:
        return None
    neg = np.sort(np.asarray(negative, dtype=float))
    pos = np.asarray(positive, dtype=float)
    below = np.searchsorted(neg, pos, side="left")
    ties = np.searchsorted(neg, pos, side="right") - below
    return float((below.sum() + 0.5 * ties.sum()) / (len(pos) * len(neg)))


def roc_curve(positive: list[float], negative: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """ROC curve, thresholds swept from above the largest score down: (false-positive rate,
    true-positive rate), from (0, 0) to (1, 1); a decision at the threshold counts as positive.
    Its area is :func:`auc`."""
    pos, neg = np.sort(np.asarray(positive, dtype=float)), np.sort(np.asarray(negative, dtype=float))
    thresholds = np.unique(np.concatenate([pos, neg]))[::-1]
    tpr = (len(pos) - np.searchsorted(pos, thresholds, side="left")) / len(pos)
    fpr = (len(neg) - np.searchsorted(neg, thresholds, side="left")) / len(neg)
    return np.concatenate([[0.0], fpr]), np.concatenate([[0.0], tpr])
