"""Shared fixtures."""

from __future__ import annotations

import pytest

from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.model.stiffness import MeshStiffnessModel


@pytest.fixture(scope="session")
def paper_pair():
    """The paper's Table 2 gear pair."""
    return load_gear_pair()


@pytest.fixture(scope="session")
def healthy_model(paper_pair):
    """Mesh-stiffness model of the healthy paper pair."""
    return MeshStiffnessModel(paper_pair)
