import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.model.games import CournotGame
from robots_nash.model.nash import solve_nash


@pytest.fixture(scope="session")
def paper_game():
    return CournotGame.paper()


@pytest.fixture(scope="session")
def ring5():
    return graphs.ring(5)


@pytest.fixture(scope="session")
def paper_ne(paper_game):
    return solve_nash(paper_game).x


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
