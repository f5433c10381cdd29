"""Fixtures for the controller tests: the airframe presets."""

from __future__ import annotations

import pytest

from sim.airframe import load_airframe


@pytest.fixture(scope="session")
def thesis():
    return load_airframe("thesis")


@pytest.fixture(scope="session")
def x500():
    return load_airframe("x500")
