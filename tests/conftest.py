"""Shared fixtures: the repository's paths and the shipped recordings."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RECORDINGS = ROOT / "recordings"
SCHEMAS = ROOT / "schemas"
EXPRESSION_NAMES = (
    "happy",
    "sad",
    "angry",
    "shy",
    "spoke-like-hesitant",
    "arc-like-hesitant",
)


@pytest.fixture(params=EXPRESSION_NAMES)
def shipped_recording(request: pytest.FixtureRequest) -> Path:
    """Each of the six recordings shipped in recordings/."""
    path = RECORDINGS / f"{request.param}.mcap"
    assert path.exists(), f"missing {path}: regenerate with the README's command"
    return path
