"""Shared fixtures of the Python tests: a seeded rng and the two-finger model."""

from __future__ import annotations

import numpy as np
import pytest

import handfit


@pytest.fixture
def rng() -> np.random.Generator:
    """A freshly seeded generator per test, so every test is reproducible on its own."""
    return np.random.default_rng(20240607)


@pytest.fixture
def model() -> handfit.HandModel:
    return handfit.HandModel.two_finger()
