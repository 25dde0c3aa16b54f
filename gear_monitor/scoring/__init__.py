"""Scoring detectors against the ground truth of simulated recordings: the detector interface
(:mod:`.detectors`) and the scorer (:mod:`.scorer`, ``gear-monitor score``)."""
