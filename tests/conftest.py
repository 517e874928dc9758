"""Shared fixtures."""

from __future__ import annotations

import os

import numpy as np
import pytest

# Debian's Chromium (never ``playwright install``) and the flags checked on this machine,
# the same as the screenshot tool's.
from app.screenshot import CHROMIUM
from app.screenshot import FLAGS as CHROMIUM_FLAGS
from pepper_mpc.config import Config, default_config


@pytest.fixture
def config() -> Config:
    return default_config()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


# ----------------------------------------------------------------------------- browser

#: CI sets PEPPER_MPC_REQUIRE_BROWSER=1: a missing browser then fails instead of skipping.
BROWSER_REQUIRED = os.environ.get("PEPPER_MPC_REQUIRE_BROWSER") == "1"


def _browser_missing() -> str:
    if not os.path.exists(CHROMIUM):
        return f"{CHROMIUM} not found"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed"
    return ""


@pytest.fixture(scope="module")
def browser():
    """A headless Chromium for one test module (Playwright gives each launch a fresh
    temporary profile)."""
    why = _browser_missing()
    if why:
        if BROWSER_REQUIRED:
            pytest.fail(f"PEPPER_MPC_REQUIRE_BROWSER=1 but {why}")
        pytest.skip(why)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_FLAGS)
        yield b
        b.close()
