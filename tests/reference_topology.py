"""A plain loop of the paper's equations on a graph that changes, for equivalence tests.

Written from the protocol stated in robots_nash/model/topology.py, agent by agent with dense
matrices, sharing no code with the package's loop (only the game's numpy gradient). Perfect
network, ideal plant (exact zero-order hold), eager estimates, implicit kink selection.

At each step s: own estimates are the true strategies; for s >= 1 the graph rule gives the
adjacency A(s) from the positions and A(s-1); both ends of every link that formed broadcast
(the handshake) besides the agents the scheme picks, with m_i^2 = beta1 + beta2 + 2 d_i(s)
and beta1, beta2 of the graph at t = 0; then eq. dsur, the estimates, eq. eta and the plant.
"""
import math

import numpy as np
from reference_loop import fault_uniform, implicit_pull


def proximity_rule(radius, drop=None, every=1):
    """A(s) from positions: a link forms at d <= radius, an existing one breaks at d > drop."""
    drop = radius if drop is None else drop

    def rule(s, x, A):
        if s % every:
            return A
        N = len(x)
        B = np.zeros_like(A)
        for i in range(N):
            for j in range(i + 1, N):
                d2 = (x[i, 0] - x[j, 0]) ** 2 + (x[i, 1] - x[j, 1]) ** 2
                if d2 <= (drop * drop if A[i, j] > 0 else radius * radius):
                    B[i, j] = B[j, i] = 1.0
        return B

    def initial(x):
        return rule(0, x, np.zeros((len(x), len(x))))

    return rule, initial


def switching_rule(As, dwell_steps):
    """Graph k of ``As`` for ``dwell_steps[k]`` steps, cycled."""
    bounds = np.cumsum(dwell_steps)

    def rule(s, x, A):
        phase = s % bounds[-1]
        return As[int(np.searchsorted(bounds, phase, side="right"))]

    return rule, lambda x: As[0]


def failure_rule(A_base, mean_up, mean_down, dt, seed):
    """Each edge (i < j, row-major) of A_base: up -> down w.p. 1 - exp(-dt/mean_up), down -> up w.p.
    1 - exp(-dt/mean_down), from the draw u(seed, s, e)."""
    pairs = [(i, j) for i in range(len(A_base)) for j in range(i + 1, len(A_base)) if A_base[i, j] > 0]
    p_down, p_up = 1 - math.exp(-dt / mean_up), 1 - math.exp(-dt / mean_down)
    up = [True] * len(pairs)

    def rule(s, x, A):
        B = np.zeros_like(A_base)
        for e, (i, j) in enumerate(pairs):
            u = fault_uniform(seed, s, e, 0)
            up[e] = (u >= p_down) if up[e] else (u < p_up)
            if up[e]:
                B[i, j] = B[j, i] = A_base[i, j]
        return B

    return rule, lambda x: A_base.copy()


def reference_changing(game, rule, initial, *, k, alpha, scheme, duration_s, dt_s, x0, period_s=None,
                       b=0.01, rho=3.0, eta0=1.0):
    """Trajectory (steps + 1, N, n), events [(step, agent)], the adjacency of every step and the
    handshake-only broadcasts, on the graph ``rule`` changes."""
    N, n = game.n_agents, game.dim
    x = np.asarray(x0, float).copy()
    v = np.zeros((N, n))
    A = np.asarray(initial(x), float)
    L0 = np.diag(A.sum(axis=1)) - A
    beta1 = alpha * np.linalg.norm(L0, axis=1).max() / k
    beta2 = (alpha - 1) * k * np.linalg.eigvalsh(L0).max() / 2
    X = np.zeros((N, N, n))
    for i in range(N):
        X[i, i] = x[i]
    Xhat = X.copy()
    eta = np.full(N, eta0)
    steps = int(round(duration_s / dt_s))
    per = None if period_s is None else int(round(period_s / dt_s))
    events, traj, graphs, handshakes = [], [x.copy()], [A.copy()], 0

    def disagreement():
        return np.array([0.5 * sum(A[i, j] * np.sum((Xhat[i] - Xhat[j]) ** 2) for j in range(N) if A[i, j] > 0)
                         for i in range(N)])

    for s in range(steps + 1):
        for i in range(N):
            X[i, i] = x[i]
        formed = set()
        if s > 0:
            B = rule(s, x, A)
            for i in range(N):
                for j in range(i + 1, N):
                    if B[i, j] > 0 and A[i, j] == 0:
                        formed.update((i, j))
            A = B
            graphs.append(A.copy())
        deg = A.sum(axis=1)
        m2 = beta1 + beta2 + 2 * deg
        err2 = np.array([np.sum((Xhat[i] - X[i]) ** 2) for i in range(N)])
        dis = disagreement()
        if s > 0:
            fired = []
            for i in range(N):
                if scheme == "continuous":
                    fire = True
                elif scheme == "periodic":
                    fire = s % per == 0
                elif scheme == "event":
                    fire = m2[i] * err2[i] >= dis[i] + rho * eta[i] and err2[i] > 0
                elif scheme == "static":
                    fire = m2[i] * err2[i] >= dis[i] and err2[i] > 0
                else:  # "never": only handshakes
                    fire = False
                if fire or i in formed:
                    handshakes += not fire
                    fired.append(i)
                    events.append((s, i))
            for j in fired:
                Xhat[j] = X[j].copy()
                err2[j] = 0.0
            if fired:
                dis = disagreement()
        if s == steps:
            break
        C = np.array([sum(A[i, j] * (Xhat[i] - Xhat[j]) for j in range(N) if A[i, j] > 0) if deg[i] > 0
                      else np.zeros((N, n)) for i in range(N)])
        grad = game.smooth_gradient(X)
        w = -k * v - grad - alpha / k * np.array([C[i, i] for i in range(N)])
        u = w - implicit_pull(game, x, v, w, dt_s)
        for i in range(N):
            for j in range(N):
                if j != i:
                    X[i, j] = X[i, j] - dt_s * alpha * C[i, j]
        if scheme == "event":
            for i in range(N):
                eta[i] = math.exp(-b * dt_s) * eta[i] + (1 - math.exp(-b * dt_s)) / b * (dis[i] - m2[i] * err2[i])
        x = x + dt_s * v + 0.5 * dt_s**2 * u
        v = v + dt_s * u
        traj.append(x.copy())
    return np.array(traj), events, graphs, handshakes
