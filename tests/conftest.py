"""Shared fixtures: the robots of the kinematics tests, given as DH rows."""

import numpy as np
import pytest

from robot.model import load_robot, robot_from_dh

ALPHA = [90, 0, 90, -90, 90, 0]


def abb_irb2400():
    return robot_from_dh("ABB IRB2400", [615, 0, 0, 755, 0, 85], [100, 705, 135, 0, 0, 0], ALPHA)


def kuka_kr6_r700():
    return robot_from_dh("KUKA KR6 R700", [400, 0, 0, 365, 0, 80], [25, 315, 35, 0, 0, 0], ALPHA)


@pytest.fixture(scope="session")
def nachi():
    return load_robot("nachi_sc300f02")


@pytest.fixture(params=["nachi", "abb", "kuka"], scope="session")
def any_robot(request):
    if request.param == "nachi":
        return load_robot("nachi_sc300f02")
    return abb_irb2400() if request.param == "abb" else kuka_kr6_r700()


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
