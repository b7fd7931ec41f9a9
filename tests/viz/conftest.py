"""Reuse the synthetic episode record of tests/io."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "io_record_factory", Path(__file__).resolve().parents[1] / "io" / "conftest.py")
_factory = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_factory)
synthetic_record = _factory.synthetic_record


@pytest.fixture(scope="session")
def record():
    return synthetic_record(steps=60)
