"""Shared fixtures for the plant tests: the presets and their Quadrotor objects."""

from __future__ import annotations

import pytest

from sim.airframe import load_airframe
from sim.quadrotor import Quadrotor


@pytest.fixture(scope="session")
def thesis():
    return load_airframe("thesis")


@pytest.fixture(scope="session")
def x500():
    return load_airframe("x500")


@pytest.fixture(scope="session", params=["thesis", "x500"])
def airframe(request):
    """Each preset in turn."""
    return load_airframe(request.param)


@pytest.fixture(scope="session")
def quad(airframe):
    return Quadrotor(airframe)
