"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest

from pepper_mpc.config import Config, default_config


@pytest.fixture
def config() -> Config:
    return default_config()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
