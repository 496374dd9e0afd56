"""Laplacian quantities against hand-computed spectra and explicit operator matrices."""
import numpy as np
import pytest

from robots_nash import graphs
from robots_nash.errors import AssumptionError, ParameterError


def explicit_RL_STSL(L: np.ndarray, n: int = 1):
    """Build R bold-L and S^T S bold-L as explicit matrices (the paper's definitions)."""
    N = L.shape[0]
    bigL = np.kron(L, np.eye(N * n))
    R = np.zeros((N * n, N * N * n))
    STS = np.zeros((N * N * n, N * N * n))
    for i in range(N):
        Ri = np.zeros((n, N * n))
        Ri[:, i * n:(i + 1) * n] = np.eye(n)
        R[i * n:(i + 1) * n, i * N * n:(i + 1) * N * n] = Ri
        Si = np.delete(np.eye(N * n), np.s_[i * n:(i + 1) * n], axis=0)
        STS[i * N * n:(i + 1) * N * n, i * N * n:(i + 1) * N * n] = Si.T @ Si
    return np.linalg.norm(R @ bigL, 2), np.linalg.norm(STS @ bigL, 2), np.linalg.norm(bigL, 2)


@pytest.mark.parametrize("N", [3, 5, 8, 11])
def test_ring_spectrum(N):
    G = graphs.ring(N)
    expected = np.sort(2 - 2 * np.cos(2 * np.pi * np.arange(N) / N))
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(G.laplacian)), expected, atol=1e-12)
    assert G.lambda2 == pytest.approx(2 - 2 * np.cos(2 * np.pi / N))
    assert G.lambda_max == pytest.approx(expected[-1])


def test_paper_ring_numbers(ring5):
    assert ring5.lambda2 == pytest.approx(1.382, abs=5e-4)  # the paper's lambda_2 = 1.382
    assert ring5.norm_RL == pytest.approx(np.sqrt(6))       # row (2, -1, -1)


@pytest.mark.parametrize("build", [lambda: graphs.ring(5), lambda: graphs.star(5), lambda: graphs.path(4),
                                   lambda: graphs.grid(2, 3), lambda: graphs.complete(4),
                                   lambda: graphs.random_connected(6, 0.5, seed=3, weights=(0.5, 2.0))])
@pytest.mark.parametrize("n", [1, 2])
def test_norms_match_explicit_operators(build, n):
    G = build()
    RL, STSL, Lnorm = explicit_RL_STSL(G.laplacian, n)
    assert G.norm_RL == pytest.approx(RL, rel=1e-10)
    assert G.norm_RL == pytest.approx(np.max(np.linalg.norm(G.laplacian, axis=1)))
    assert G.norm_STSL == pytest.approx(STSL, rel=1e-10)
    assert G.norm_L == pytest.approx(Lnorm, rel=1e-10)
    assert G.norm_L == pytest.approx(G.lambda_max)


def test_star_and_complete_spectra():
    # star: eigenvalues 0, 1 (N-2 times), N; complete: 0, N (N-1 times)
    S = graphs.star(6)
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(S.laplacian)), [0, 1, 1, 1, 1, 6], atol=1e-12)
    K = graphs.complete(5)
    assert K.lambda2 == pytest.approx(5) and K.lambda_max == pytest.approx(5)


def test_disconnected_refused():
    A = np.zeros((4, 4))
    A[0, 1] = A[1, 0] = A[2, 3] = A[3, 2] = 1
    with pytest.raises(AssumptionError, match="Assumption 3.*not connected"):
        graphs.Graph(A)


def test_digraph_checks():
    D = graphs.directed_ring(4)
    assert D.directed and D.lambda2 > 0
    A = np.zeros((3, 3))
    A[0, 1] = A[1, 2] = A[2, 0] = 1
    A[0, 2] = 1  # agent 0 out-degree 2, in-degree 1
    with pytest.raises(AssumptionError, match="weight-balanced"):
        graphs.Graph(A, directed=True)
    B = np.zeros((3, 3))
    B[0, 1] = B[1, 0] = 1
    B[1, 2] = 1
    with pytest.raises(AssumptionError, match="strongly connected"):
        graphs.Graph(B, directed=True)
    with pytest.raises(AssumptionError, match="symmetric"):
        graphs.Graph(A)


def test_seeded_random_is_reproducible_and_connected():
    a = graphs.random_connected(30, 0.1, seed=7)
    b = graphs.random_connected(30, 0.1, seed=7)
    np.testing.assert_array_equal(a.A, b.A)
    assert a.lambda2 > 0


def test_bad_builder_inputs():
    with pytest.raises(ParameterError, match="ring: n_agents"):
        graphs.ring(2)
    with pytest.raises(ParameterError, match="p"):
        graphs.random_connected(5, 1.5, seed=0)
    with pytest.raises(ParameterError, match="adjacency"):
        graphs.Graph(-np.ones((2, 2)))
