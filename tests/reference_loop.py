"""A deliberately plain implementation of eq. dsur + eqs. eta / der, for equivalence tests.

Written from the paper, agent by agent with dense matrices and explicit sums, sharing no
code with robots_nash's loop except the game's smooth gradient (its numpy definition) and
the plant formula. Faults follow the documented model (robots_nash.model.network): per directed
edge e = (i, j) agent i holds r_ij, the last value of j's that arrived; the message j sends
on e at step s is lost when u0 < loss and otherwise arrives d = lo + floor(u1 (hi - lo + 1))
steps later, with u0, u1 the counter-based draws below; values are rounded to the quantum.
"""
import math

import numpy as np

M64 = (1 << 64) - 1


def mix64(z):
    z &= M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return z ^ (z >> 31)


def fault_uniform(seed, step, edge, stream):
    h = mix64((mix64((mix64(seed) + step) & M64) + 2 * edge + stream) & M64)
    return (h >> 11) * 2.0**-53


def implicit_pull(game, x, v, w, dt):
    """s_i = proj_{beta_i B}((x_i - c_i + dt v_i) / dt^2 + w_i), agent by agent."""
    s = np.zeros_like(w)
    for i in range(game.n_agents):
        z = (x[i] - game.centers[i] + dt * v[i]) / dt**2 + w[i]
        r = np.linalg.norm(z)
        s[i] = z * min(1.0, game.beta[i] / max(r, 1e-300))
    return s


def explicit_subgradient(game, x, grad):
    """grad_i + beta_i (x_i - c_i) / |x_i - c_i|; at the kink the min-norm element of the ball."""
    g = np.zeros_like(grad)
    for i in range(game.n_agents):
        d = x[i] - game.centers[i]
        r = np.linalg.norm(d)
        if r > 0:
            g[i] = grad[i] + game.beta[i] * d / r
        else:
            gn = np.linalg.norm(grad[i])
            g[i] = grad[i] * (1 - game.beta[i] / gn) if gn > game.beta[i] else 0.0
    return g


def reference_run(game, graph, *, k, alpha, scheme, period_s=None, b=0.01, rho=3.0, eta0=1.0,
                  duration_s, dt_s, x0=None, kink="implicit", faults=None, info=None, estimate_deadzone=0.0,
                  sample_period_s=None):
    """Trajectory (steps + 1, N, n) and events [(step, agent)] of the paper's loop.

    ``scheme`` is a name, or a callable ``step -> name`` for a run whose scheme changes: from a
    step whose name differs from the previous step's, that scheme decides, and a trigger that
    starts there starts with ``eta = eta0`` (as ``Simulation.set_scheme``).

    ``"periodic_event"``: the event rule's trigger checked only at steps that are multiples of
    ``sample_period_s`` (eta advanced at every step, as for every scheme here).

    ``estimate_deadzone`` (epsilon): row i's estimates stand still while ``||S_i C_i||_inf < epsilon``.

    ``info`` (a dict), if given, receives ``first_tie``: the first step at which a quantised
    broadcast value lay within 1e-9 of half-way between two grid points (where any rounding
    difference picks the other grid point; None if none did).
    """
    N, n = game.n_agents, game.dim
    A = graph.A
    deg = A.sum(axis=1)
    edges = [tuple(e) for e in graph.edges]
    loss, lo, hi, q, seed = 0.0, 0, 0, 0.0, 0
    if faults is not None:
        loss, q, seed = faults.loss, faults.quantum, faults.seed
        d = faults.delay_steps
        lo, hi = (d, d) if np.isscalar(d) else d

    ties = []

    def quant(val):
        if q == 0:
            return val
        r = val / q
        if np.any(np.abs(np.abs(r - np.floor(r)) - 0.5) < 1e-9):
            ties.append(s)
        return np.rint(r) * q

    s = 0

    x = (game.default_x0() if x0 is None else np.asarray(x0, float)).copy()
    v = np.zeros((N, n))
    X = np.zeros((N, N, n))
    for i in range(N):
        X[i, i] = x[i]
    Xhat = quant(X.copy())
    R = {e: Xhat[e[1]].copy() for e in edges}  # what i holds of j, for e = (i, j)
    queue = []  # (arrival step, send order, e, value)

    def disagreement():
        return np.array([0.5 * sum(A[i, j] * np.sum((Xhat[i] - R[(i, j)]) ** 2) for j in range(N) if A[i, j] > 0)
                         for i in range(N)])

    beta1 = alpha * graph.norm_RL / k
    beta2 = (alpha - 1) * k * graph.norm_L / 2
    eta = np.full(N, eta0)
    steps = int(round(duration_s / dt_s))
    per = None if period_s is None else int(round(period_s / dt_s))
    sample = None if sample_period_s is None else int(round(sample_period_s / dt_s))
    events, traj, sent = [], [x.copy()], 0
    scheme_at = scheme if callable(scheme) else (lambda step: scheme)
    current = scheme_at(0)
    for s in range(steps + 1):
        if scheme_at(s) != current:
            current = scheme_at(s)
            eta = np.full(N, eta0)
        for i in range(N):
            X[i, i] = x[i]
        due = sorted(m for m in queue if m[0] == s)
        queue = [m for m in queue if m[0] != s]
        for _, _, e, val in due:
            R[e] = val
        err2 = np.array([np.sum((Xhat[i] - X[i]) ** 2) for i in range(N)])
        dis = disagreement()
        if s > 0:
            fired = []
            for i in range(N):
                m2 = beta1 + beta2 + 2 * deg[i]
                if current == "continuous":
                    fire = True
                elif current == "periodic":
                    fire = s % per == 0
                elif current == "event":
                    fire = m2 * err2[i] >= dis[i] + rho * eta[i] and err2[i] > 0
                elif current == "periodic_event":
                    fire = s % sample == 0 and m2 * err2[i] >= dis[i] + rho * eta[i] and err2[i] > 0
                else:  # static
                    fire = m2 * err2[i] >= dis[i] and err2[i] > 0
                if fire:
                    fired.append(i)
                    events.append((s, i))
            for j in fired:
                Xhat[j] = quant(X[j].copy())
                err2[j] = np.sum((Xhat[j] - X[j]) ** 2)
                for e_idx, e in enumerate(edges):
                    if e[1] != j:
                        continue
                    if fault_uniform(seed, s, e_idx, 0) < loss:
                        continue
                    delay = lo + int(fault_uniform(seed, s, e_idx, 1) * (hi - lo + 1))
                    if delay == 0:
                        R[e] = Xhat[j].copy()
                    else:
                        queue.append((s + delay, sent, e, Xhat[j].copy()))
                        sent += 1
            if fired:
                dis = disagreement()
        if s == steps:
            break
        C = np.array([sum(A[i, j] * (Xhat[i] - R[(i, j)]) for j in range(N) if A[i, j] > 0) for i in range(N)])
        grad = game.smooth_gradient(X)
        w = -k * v - grad - alpha / k * np.array([C[i, i] for i in range(N)])
        if kink == "implicit":
            u = w - implicit_pull(game, x, v, w, dt_s)
        else:
            u = w - (explicit_subgradient(game, x, grad) - grad)
        for i in range(N):
            if max(np.abs(C[i, j]).max() for j in range(N) if j != i) < estimate_deadzone:
                continue  # the estimate deadzone: S_i C_i too small to move on
            for j in range(N):
                if j != i:
                    X[i, j] = X[i, j] - dt_s * alpha * C[i, j]
        for i in range(N):
            m2 = beta1 + beta2 + 2 * deg[i]
            eta[i] = math.exp(-b * dt_s) * eta[i] + (1 - math.exp(-b * dt_s)) / b * (dis[i] - m2 * err2[i])
        x = x + dt_s * v + 0.5 * dt_s**2 * u
        v = v + dt_s * u
        traj.append(x.copy())
    if info is not None:
        info["first_tie"] = ties[0] if ties else None
    return np.array(traj), events
