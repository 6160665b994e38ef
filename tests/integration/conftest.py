"""Markers of the integration tests."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "octave: compares with GNU Octave's fuzzy-logic-toolkit (skipped where octave or the toolkit is missing)",
    )
