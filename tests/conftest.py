"""Shared fixtures: the project's model and gains (immutable, so one instance serves every test)."""
import pytest

from hydroexo_control.controllers import ControllerGains
from hydroexo_sim.model import ExoModel


@pytest.fixture(scope="session")
def model():
    return ExoModel.default()


@pytest.fixture(scope="session")
def gains():
    return ControllerGains.default()
