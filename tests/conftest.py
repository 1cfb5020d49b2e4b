"""Shared fixtures. Tests run with LITEBOT_FAST=1 (set by `make test`), which shrinks notebook loops."""

import os

import pytest

os.environ.setdefault("LITEBOT_FAST", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def rng():
    return __import__("numpy").random.default_rng(0)
