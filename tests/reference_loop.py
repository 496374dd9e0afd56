"""A deliberately plain implementation of eq. dsur + eqs. eta / der, for equivalence tests.

Written from the paper, agent by agent with dense matrices and explicit sums, sharing no
code with robots_nash's loop except the game's cost gradients and the plant formula.
"""
import math

import numpy as np


def reference_run(game, graph, *, k, alpha, scheme, period_s=None, b=0.01, rho=3.0, eta0=1.0,
                  duration_s, dt_s, x0=None, kink="implicit"):
    N, n = game.n_agents, game.dim
    A = graph.A
    deg = A.sum(axis=1)
    x = (game.default_x0() if x0 is None else np.asarray(x0, float)).copy()
    v = np.zeros((N, n))
    X = np.zeros((N, N, n))
    for i in range(N):
        X[i, i] = x[i]
    Xhat = X.copy()
    beta1 = alpha * graph.norm_RL / k
    beta2 = (alpha - 1) * k * graph.norm_L / 2
    eta = np.full(N, eta0)
    steps = int(round(duration_s / dt_s))
    per = None if period_s is None else int(round(period_s / dt_s))
    events, traj = [], [x.copy()]
    for s in range(steps + 1):
        for i in range(N):
            X[i, i] = x[i]
        err2 = np.array([np.sum((Xhat[i] - X[i]) ** 2) for i in range(N)])
        dis = np.array([0.5 * sum(A[i, j] * np.sum((Xhat[i] - Xhat[j]) ** 2) for j in range(N)) for i in range(N)])
        if s > 0:
            for i in range(N):
                m2 = beta1 + beta2 + 2 * deg[i]
                if scheme == "continuous":
                    fire = True
                elif scheme == "periodic":
                    fire = s % per == 0
                elif scheme == "event":
                    fire = m2 * err2[i] >= dis[i] + rho * eta[i] and err2[i] > 0
                else:  # static
                    fire = m2 * err2[i] >= dis[i] and err2[i] > 0
                if fire:
                    events.append((s, i))
            fired = [i for (t, i) in events if t == s]
            for i in fired:
                Xhat[i] = X[i]
                err2[i] = 0.0
            if fired:
                dis = np.array([0.5 * sum(A[i, j] * np.sum((Xhat[i] - Xhat[j]) ** 2) for j in range(N))
                                for i in range(N)])
        if s == steps:
            break
        C = np.array([sum(A[i, j] * (Xhat[i] - Xhat[j]) for j in range(N)) for i in range(N)])
        w = -k * v - game.smooth_gradient(X) - alpha / k * np.array([C[i, i] for i in range(N)])
        if kink == "implicit":
            u = w - game.implicit_pull(x, v, w, dt_s)
        else:
            u = -k * v - game.subgradient(X) - alpha / k * np.array([C[i, i] for i in range(N)])
        for i in range(N):
            for j in range(N):
                if j != i:
                    X[i, j] = X[i, j] - dt_s * alpha * C[i, j]
        for i in range(N):
            m2 = beta1 + beta2 + 2 * deg[i]
            eta[i] = math.exp(-b * dt_s) * eta[i] + (1 - math.exp(-b * dt_s)) / b * (dis[i] - m2 * err2[i])
        x = x + dt_s * v + 0.5 * dt_s**2 * u
        v = v + dt_s * u
        traj.append(x.copy())
    return np.array(traj), events
