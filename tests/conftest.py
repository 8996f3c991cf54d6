import numpy as np
import pytest

import bimanual


@pytest.fixture(scope="session")
def robot():
    return bimanual.Robot.humanoid()


@pytest.fixture(scope="session")
def humanoid_urdf_path(tmp_path_factory):
    return bimanual.assets.path("robots/humanoid.urdf", directory=tmp_path_factory.mktemp("assets"))


@pytest.fixture()
def rng():
    return np.random.default_rng(20261213)


def random_q(arm, rng, n):
    lo, hi = arm.limits[:, 0], arm.limits[:, 1]
    return rng.uniform(lo, hi, size=(n, arm.dof))
