"""Periodic communication, exactly and locally: the sampled loop linearised at the NE, its
one-period map, the spectral radius ``rho(Delta)`` and the period limit ``Delta*``.

Theorem 2's ``tau`` (eq. ``tau``, :func:`~robots_nash.model.theory.conditions.tau_bound`) is sufficient (and
undefined for the paper's gains). The necessary and sufficient local answer is the spectral
radius ``rho(Delta)`` of the loop's one-period map linearised at the NE
(:func:`linearise_sampled_loop`, :meth:`LoopLinearisation.spectral_radius`): exactly the discrete
step of eq. ``dsur`` that :mod:`robots_nash.sim.simulation` performs with the ideal plant, the
smooth gradient by central differences, the nonsmooth pull by its exact derivative
(:func:`~robots_nash.model.operator.pull_derivative`). :func:`periodic_stability_limit` finds
where ``rho`` crosses 1 and sets it beside the consensus bounds :func:`consensus_period_limit`
and :func:`grounded_consensus_period_limit`, which explain it.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np

from ...errors import ParameterError
from ..games import Game
from ..graphs import Graph
from ..nash import solve_nash
from ..operator import estimate_gradient_jacobian, pull_derivative

__all__ = ["LoopLinearisation", "PeriodicLimit", "consensus_period_limit", "default_max_period",
           "grounded_consensus_period_limit", "linearise_sampled_loop", "periodic_spectral_radius",
           "periodic_stability_limit"]


# ---- consensus bounds on the period -----------------------------------------------------------
def _euler_limit(alpha: float, M: np.ndarray) -> float:
    """``min 2 Re(mu) / (alpha |mu|^2)`` over the nonzero eigenvalues ``mu`` of ``M`` (inf: none)."""
    mu = np.linalg.eigvals(M)
    mu = mu[np.abs(mu) > 1e-9 * max(1.0, float(np.abs(mu).max(initial=0.0)))]
    return float(np.min(2.0 * mu.real / (alpha * np.abs(mu) ** 2))) if mu.size else math.inf


def consensus_period_limit(alpha: float, graph: Graph) -> float:
    """``2 / (alpha lambda_max(L))``: the period limit of forward Euler on ``x' = -alpha L x``.

    Where it comes from: with ``xh`` held over a period, eq. ``dsur`` moves the estimates
    ``x^i_-i`` by exactly ``-alpha Delta S_i (L xh)_i`` from one broadcast to the next,
    whatever dt is (the estimate update is exact over each step). With ``xh = x^i`` at the
    broadcast, that is one forward-Euler step of length ``Delta`` of the consensus flow
    ``x' = -alpha (L kron I) x``: mode ``lambda`` of ``L`` is multiplied by
    ``1 - alpha Delta lambda`` per period, inside the unit disc iff
    ``Delta < 2 Re(lambda) / (alpha |lambda|^2)``; the minimum over the nonzero eigenvalues
    is returned (``2 / (alpha lambda_max(L))`` on an undirected graph). See
    :func:`grounded_consensus_period_limit` for the refinement the loop actually obeys.

    Returns
    -------
    float
        The bound (s); ``inf`` for a graph with no nonzero Laplacian eigenvalue.
    """
    if graph.spectral_method == "sparse" and not graph.directed:
        return 2.0 / (alpha * graph.lambda_max) if graph.lambda_max > 0 else math.inf
    return _euler_limit(alpha, graph.laplacian)


def grounded_consensus_period_limit(alpha: float, graph: Graph) -> float:
    """``min_j 2 / (alpha lambda_max(L_-j))``, ``L_-j`` = L without row and column j.

    The column of estimates of agent j, ``y_j = (x^i_j)_{i != j}``, jumps per period by
    ``-alpha Delta (L_-j y_j + L_{-j, j} x_j)``: a forward-Euler consensus step in which
    entry j is not an estimate but the true strategy ``x_j``, held on the (slow,
    second-order) plant. Pinning ``x_j`` grounds the Laplacian, so each column is stable
    iff ``Delta < 2 / (alpha lambda_max(L_-j))`` (the ``Re / |.|^2`` form on a digraph).
    By eigenvalue interlacing ``lambda_max(L_-j) <= lambda_max(L)``: this is never below
    :func:`consensus_period_limit`, and equal to it when some eigenvector of
    ``lambda_max(L)`` vanishes at an agent j (ring(5), complete graphs): that mode of
    ``y_j`` does not touch ``x_j`` at all, so ``1 - alpha Delta lambda_max`` is an exact
    eigenvalue of the one-period map.

    Returns
    -------
    float
        The bound (s); ``inf`` for N = 1.
    """
    L, N = graph.laplacian, graph.n_agents
    keep = [np.delete(np.arange(N), j) for j in range(N)]
    return min((_euler_limit(alpha, L[np.ix_(r, r)]) for r in keep), default=math.inf)



# ---- the linearised loop and its one-period map -----------------------------------------------
@dataclass
class LoopLinearisation:
    """The sampled loop of :mod:`robots_nash.sim.simulation` linearised around the NE.

    State ``z = (x, v, y, xh)``, flattened: strategies ``x`` (N n), velocities ``v`` (N n),
    the off-diagonal estimates ``y = (x^i_j)_{j != i}`` (N (N-1) n, row-major in (i, j, c))
    and the held broadcasts ``xh`` (N N n). The own entries ``x^i_i = x_i`` are not states
    (the loop ties them to the plant each step). One loop step of length ``tau`` with ``xh``
    held (:meth:`step`)::

        u   = K z                                     (eq. dsur + pull selection, linearised)
        x  <- x + tau v + tau^2 / 2 u,   v <- v + tau u   (IdealPlant: exact zero-order hold)
        y  <- y + tau Y z                              (Y z = -alpha S (L kron I) xh)

    and a broadcast (everyone) sets ``xh <- x^i`` with the own entries ``x_i``.

    Attributes
    ----------
    control : (N n, m) array
        ``K``: ``du = K dz``.
    estimate_rate : (N (N-1) n, m) array
        ``Y``.
    broadcast : (N N n, N n + N (N-1) n) array
        ``xh`` after a broadcast as a function of ``(x, y)``.
    held_at_kink : (N,) bool array
        Agents held at their kink (see :func:`~robots_nash.model.operator.pull_derivative`).
    nash_equilibrium : (N, n) array
    dt_s : float
        The loop step (s).
    n_agents, dim : int
    """

    control: np.ndarray
    estimate_rate: np.ndarray
    broadcast: np.ndarray
    held_at_kink: np.ndarray
    nash_equilibrium: np.ndarray
    dt_s: float
    n_agents: int
    dim: int

    @property
    def sizes(self) -> tuple[int, int, int]:
        """``(N n, N (N-1) n, N N n)``: sizes of x (and v), y and xh."""
        N, n = self.n_agents, self.dim
        return N * n, N * (N - 1) * n, N * N * n

    def step(self, tau_s: float | None = None) -> np.ndarray:
        """Jacobian (m, m) of one loop step of length ``tau_s`` (default ``dt_s``), ``xh`` held.

        ``tau_s < dt_s`` is a shortened last step (the control and the pull selection still
        use ``dt_s``), as :meth:`period_map` uses for a ``Delta`` between two multiples of
        dt, which makes ``rho(Delta)`` continuous.
        """
        tau = self.dt_s if tau_s is None else float(tau_s)
        mx, my, mh = self.sizes
        m = 2 * mx + my + mh
        A = np.eye(m)
        A[:mx] += 0.5 * tau * tau * self.control
        A[:mx, mx:2 * mx] += tau * np.eye(mx)
        A[mx:2 * mx] += tau * self.control
        A[2 * mx:2 * mx + my] += tau * self.estimate_rate
        return A

    def period_map(self, period_s: float) -> np.ndarray:
        """One-period map on ``(x, v, y)`` just after a broadcast, shape (m_r, m_r).

        ``Delta = P dt + r``: P loop steps (and one of length ``r`` when ``Delta`` is not a
        multiple of dt) with ``xh`` held at the broadcast ``xh = B (x, y)``. It equals
        ``Pi A^P Q`` (``A`` = :meth:`step`, ``Q`` embeds ``(x, v, y)`` with ``xh`` just
        broadcast, ``Pi`` drops ``xh``), whose nonzero spectrum is that of the full-state
        map "steps, then broadcast"; it is composed without forming ``A^P``: with ``xh``
        held, ``y`` moves by the constant ``dt Y xh`` per step, so only the (2 N n)-sized
        ``(x, v)`` block needs powers, by repeated squaring (O(log P) small products).
        Non-finite entries mean an overflow (rho huge).
        """
        P, r = self._split(period_s)
        W = self._strategy_power(P)
        if r > 0:
            W = self._strategy_step(W, P, r)
        return self._assemble(W, P * self.dt_s + r)

    def spectral_radius(self, period_s: float) -> float:
        """``rho(Delta)``: largest |eigenvalue| of :meth:`period_map` (< 1: locally stable);
        ``inf`` when the map overflows."""
        with np.errstate(over="ignore", invalid="ignore"):
            return _rho(self.period_map(period_s))

    def _split(self, period_s: float) -> tuple[int, float]:
        ratio = float(period_s) / self.dt_s
        P = int(math.floor(ratio + 1e-9))
        r = (ratio - P) * self.dt_s
        return P, r if r > 1e-9 * self.dt_s else 0.0

    # (x, v) after s steps as W_s @ (x0, v0, y0, xh): W_{s+1} = Phi W_s + [0, Gam, s tau Gam Yh + Lam]
    def _blocks(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``Phi`` (step of (x, v)), ``Gam`` (input from y), ``Lam`` (input from xh) for a step ``tau``."""
        mx, my, _ = self.sizes
        Bu = np.vstack([0.5 * tau * tau * np.eye(mx), tau * np.eye(mx)])
        T = np.eye(2 * mx)
        T[:mx, mx:] += tau * np.eye(mx)
        K = self.control
        return T + Bu @ K[:, :2 * mx], Bu @ K[:, 2 * mx:2 * mx + my], Bu @ K[:, 2 * mx + my:]

    def _strategy_power(self, P: int) -> np.ndarray:
        """``W_P`` by repeated squaring of ``(Phi^a, S0(a), S1(a))``.

        ``W_P = [Phi^P, S0 Gam, S0 Lam + dt S1 Gam Yh]`` with ``S0(a) = sum_{i<a} Phi^i``,
        ``S1(a) = sum_{s<a} s Phi^{a-1-s}``; for ``P = a + b``: ``S0 = S0(a) + Phi^a S0(b)``,
        ``S1 = Phi^b S1(a) + a S0(b) + S1(b)``.
        """
        Phi, Gam, Lam = self._dt_blocks
        I0 = np.eye(2 * self.sizes[0])
        acc = (I0, np.zeros_like(I0), np.zeros_like(I0), 0)  # (Phi^a, S0, S1, a) of the product so far
        sq = (Phi, I0.copy(), np.zeros_like(I0), 1)
        while P:
            if P & 1:
                acc = _compose(acc, sq)
            P >>= 1
            if P:
                sq = _compose(sq, sq)
        Pa, S0, S1, _ = acc
        return np.hstack([Pa, S0 @ Gam, S0 @ Lam + self.dt_s * (S1 @ (Gam @ self._Yh))])

    def _strategy_block_start(self) -> np.ndarray:
        mx, my, mh = self.sizes
        return np.hstack([np.eye(2 * mx), np.zeros((2 * mx, my + mh))])

    def _strategy_step(self, W: np.ndarray, s: int, tau: float) -> np.ndarray:
        """``W_{s+1}`` from ``W_s`` for a step of length ``tau`` (after s steps of dt)."""
        mx, my, _ = self.sizes
        Phi, Gam, Lam = self._blocks(tau) if tau != self.dt_s else self._dt_blocks
        out = Phi @ W
        out[:, 2 * mx:2 * mx + my] += Gam
        out[:, 2 * mx + my:] += Lam + (s * self.dt_s) * (Gam @ self._Yh)
        return out

    def _assemble(self, W: np.ndarray, c: float) -> np.ndarray:
        """The reduced map from ``W`` and ``c`` (s): ``y_end = y0 + c Yh xh``, ``xh = Bx x0 + By y0``."""
        mx, my, _ = self.sizes
        Wq, Wy, Wh = W[:, :2 * mx], W[:, 2 * mx:2 * mx + my], W[:, 2 * mx + my:]
        Bx, By = self.broadcast[:, :mx], self.broadcast[:, mx:]
        R = np.zeros((2 * mx + my, 2 * mx + my))
        R[:2 * mx, :2 * mx] = Wq
        R[:2 * mx, :mx] += Wh @ Bx
        R[:2 * mx, 2 * mx:] = Wy + Wh @ By
        R[2 * mx:, :mx] = c * (self._Yh @ Bx)
        R[2 * mx:, 2 * mx:] = np.eye(my) + c * (self._Yh @ By)
        return R

    @cached_property
    def _Yh(self) -> np.ndarray:
        """``Y`` restricted to its ``xh`` columns (the others are 0), (N (N-1) n, N N n)."""
        return self.estimate_rate[:, 2 * self.sizes[0] + self.sizes[1]:]

    @cached_property
    def _dt_blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._blocks(self.dt_s)


def _compose(first: tuple, then: tuple) -> tuple:
    """``(Phi^{a+b}, S0(a+b), S1(a+b), a+b)`` from the a-step ``first`` and the b-step ``then``."""
    Pa, S0a, S1a, a = first
    Pb, S0b, S1b, b = then
    return Pb @ Pa, S0a + Pa @ S0b, Pb @ S1a + a * S0b + S1b, a + b


def _rho(M: np.ndarray) -> float:
    """Spectral radius; ``inf`` for a matrix with non-finite entries (an overflowed product)."""
    if not M.size:
        return 0.0
    if not np.all(np.isfinite(M)):
        return math.inf
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def linearise_sampled_loop(game: Game, graph: Graph, k: float, alpha: float, dt_s: float,
                           nash_equilibrium: np.ndarray | None = None, kink: str = "implicit",
                           h: float = 1e-6) -> LoopLinearisation:
    """Linearise the loop of :func:`robots_nash.sim.simulation.simulate` (ideal plant,
    :class:`~robots_nash.sim.plant.IdealPlant`) at the NE.

    Per step of eq. ``dsur``, with ``xh`` held: ``w = -k v - g(x^i) - (alpha / k) R (L kron I) xh``,
    ``u = w - s`` (``s`` the pull selection, see :func:`~robots_nash.model.operator.pull_derivative`),
    the exact zero-order hold on ``x, v`` and ``y += -alpha dt S (L kron I) xh`` (see
    :class:`LoopLinearisation`). ``g`` (smooth part) is linearised by central differences
    (:func:`~robots_nash.model.operator.estimate_gradient_jacobian`); the nonsmooth pull by
    :func:`~robots_nash.model.operator.pull_derivative`.

    Parameters
    ----------
    game, graph : the game and communication graph.
    k, alpha : float
        Rule gains (1/s).
    dt_s : float
        Loop step (s).
    nash_equilibrium : (N, n) array, optional
        Defaults to :func:`~robots_nash.model.nash.solve_nash`.
    kink : {"implicit", "explicit"}
        The rule's pull selection.
    h : float
        Relative central-difference step.
    """
    N, n = game.n_agents, game.dim
    xs = (solve_nash(game).x if nash_equilibrium is None
          else np.asarray(nash_equilibrium, dtype=float).reshape(N, n))
    mx, mX = N * n, N * N * n
    own = ((np.arange(N) * (N + 1))[:, None] * n + np.arange(n)).ravel()  # flat (i, i, c)
    off = np.setdiff1d(np.arange(mX), own)
    E_own = np.zeros((mX, mx))
    E_own[own, np.arange(mx)] = 1.0
    P_off = np.zeros((mX, off.size))
    P_off[off, np.arange(off.size)] = 1.0
    Lk = np.kron(graph.laplacian, np.eye(N * n))  # (L kron I) xh: the consensus terms C
    G = estimate_gradient_jacobian(game, xs, h)
    Dx, Dv, Dw, held = pull_derivative(game, xs, dt_s, kink)
    sx, sv = slice(0, mx), slice(mx, 2 * mx)
    sy, sh = slice(2 * mx, 2 * mx + off.size), slice(2 * mx + off.size, None)
    m = 2 * mx + off.size + mX
    W = np.zeros((mx, m))  # dw/dz
    W[:, sx], W[:, sv], W[:, sy] = -G @ E_own, -k * np.eye(mx), -G @ P_off
    W[:, sh] = -(alpha / k) * E_own.T @ Lk
    K = (np.eye(mx) - Dw) @ W
    K[:, sx] -= Dx
    K[:, sv] -= Dv
    if not np.all(np.isfinite(K)):
        raise ParameterError("game", "a finite linearisation of the loop at the NE", "non-finite derivatives")
    Y = np.zeros((off.size, m))
    Y[:, sh] = -alpha * P_off.T @ Lk
    return LoopLinearisation(control=K, estimate_rate=Y, broadcast=np.hstack([E_own, P_off]),
                             held_at_kink=held, nash_equilibrium=xs, dt_s=float(dt_s),
                             n_agents=N, dim=n)


@dataclass
class PeriodicLimit:
    """The periodic stability limit ``Delta*`` of the linearised loop (see :func:`periodic_stability_limit`).

    Attributes
    ----------
    dt_s : float
        Loop step (s).
    largest_stable_s : float or None
        Largest ``Delta = P dt`` such that every multiple of dt up to it has ``rho < 1``
        (None when already ``Delta = dt`` is unstable).
    first_unstable_s : float or None
        ``largest_stable_s + dt``, where ``rho >= 1`` (None when no multiple up to
        ``max_period_s`` is unstable).
    rho_largest_stable, rho_first_unstable : float or None
        ``rho`` there.
    crossing_s : float or None
        The continuous ``Delta`` in between where ``rho(Delta) = 1`` (last step shortened).
    consensus_limit_s : float
        :func:`consensus_period_limit`, ``2 / (alpha lambda_max(L))`` when undirected.
    grounded_limit_s : float
        :func:`grounded_consensus_period_limit`, ``min_j 2 / (alpha lambda_max(L_-j))``.
    max_period_s : float
        Largest ``Delta`` examined.
    """

    dt_s: float
    largest_stable_s: float | None
    first_unstable_s: float | None
    rho_largest_stable: float | None
    rho_first_unstable: float | None
    crossing_s: float | None
    consensus_limit_s: float
    grounded_limit_s: float
    max_period_s: float

    def to_dict(self) -> dict:
        """Plain floats; an infinite bound (N = 1) becomes None (JSON has no inf)."""
        return {key: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for key, v in asdict(self).items()}


def default_max_period(consensus_limit_s: float, dt_s: float) -> float:
    """Default scan range of :func:`periodic_stability_limit`: ``max(3 * limit, 20 dt)`` (s)."""
    return max(3.0 * consensus_limit_s if math.isfinite(consensus_limit_s) else 0.0, 20.0 * dt_s)


def periodic_spectral_radius(game: Game, graph: Graph, k: float, alpha: float, dt_s: float, period_s: float,
                             nash_equilibrium: np.ndarray | None = None, kink: str = "implicit") -> float:
    """``rho(Delta)`` of the linearised one-period map (:meth:`LoopLinearisation.spectral_radius`).

    ``rho < 1``: the NE is locally exponentially stable under periodic communication every
    ``period_s``, the deviation shrinking by about ``rho`` per period; ``rho > 1``: it grows.
    """
    lin = linearise_sampled_loop(game, graph, k, alpha, dt_s, nash_equilibrium, kink)
    return lin.spectral_radius(period_s)


def periodic_stability_limit(game: Game, graph: Graph, k: float, alpha: float, dt_s: float,
                             nash_equilibrium: np.ndarray | None = None, kink: str = "implicit",
                             max_period_s: float | None = None,
                             linearisation: LoopLinearisation | None = None,
                             method: str = "scan") -> PeriodicLimit:
    """Find ``Delta*``, the periodic stability limit of the linearised loop.

    ``method="scan"`` evaluates ``rho`` at ``Delta = P dt`` for ``P = 1, 2, ...`` (one
    matrix product and one eigenvalue problem per P) up to the first ``rho >= 1`` or
    ``max_period_s`` (default :func:`default_max_period`: three times
    :func:`consensus_period_limit`, at least 20 dt). ``method="bisect"`` doubles P until
    ``rho >= 1``, then bisects: O(log P) eigenvalue problems, exact when ``rho(P dt) - 1``
    changes sign once (it does in every case we scanned: ring, path, star, complete; the
    tests compare both). Either way ``rho(Delta) = 1`` is then solved on the continuous
    ``Delta`` between the last stable and the first unstable multiple (regula falsi, last step
    shortened, see :meth:`LoopLinearisation.period_map`).

    What it finds: the limit is set by the estimates, not by the strategies. For the
    paper's ring(5), k = 4, alpha = 5 the crossing is ``2 / (alpha lambda_max(L)) =
    0.110557`` s to 1e-12 for any dt (0.01 and 0.001 s alike), and just above it
    ``rho(Delta) = alpha Delta lambda_max - 1`` exactly (e.g. 1.1708 at 0.12 s): see
    :func:`grounded_consensus_period_limit` for why. On graphs where no
    ``lambda_max``-eigenvector vanishes at an agent (path, star) the crossing sits just
    below the grounded bound ``min_j 2 / (alpha lambda_max(L_-j))`` (within 0.01 % for
    path(5) and star(5)) and above ``2 / (alpha lambda_max(L))``; k barely matters.

    Parameters
    ----------
    game, graph, k, alpha, dt_s, nash_equilibrium, kink :
        As for :func:`linearise_sampled_loop`.
    max_period_s : float, optional
        Largest ``Delta`` (s) examined.
    linearisation : LoopLinearisation, optional
        Reuse one (the other arguments but ``graph`` and ``alpha`` are then ignored).
    method : {"scan", "bisect"}
    """
    lin = linearisation or linearise_sampled_loop(game, graph, k, alpha, dt_s, nash_equilibrium, kink)
    cons, grounded = consensus_period_limit(alpha, graph), grounded_consensus_period_limit(alpha, graph)
    dt = lin.dt_s
    if max_period_s is None:
        max_period_s = default_max_period(cons, dt)
    P_max = max(1, int(math.floor(max_period_s / dt + 1e-9)))
    if method == "scan":
        found = _scan_multiples(lin, P_max)
    elif method == "bisect":
        found = _bisect_multiples(lin, P_max)
    else:
        raise ParameterError("method", "'scan' or 'bisect'", method)
    P_ok, rho_ok, P_bad, rho_bad = found
    crossing = None
    if P_ok and P_bad:
        crossing = _illinois(lambda d: math.log(lin.spectral_radius(d)), P_ok * dt, P_bad * dt, 1e-9 * dt)
    return PeriodicLimit(dt, P_ok * dt if P_ok else None, P_bad * dt if P_bad else None, rho_ok, rho_bad,
                         crossing, cons, grounded, P_max * dt)


def _scan_multiples(lin: LoopLinearisation, P_max: int) -> tuple:
    """``(P_ok, rho_ok, P_bad, rho_bad)``: every P up to the first ``rho >= 1`` (0 / None: none)."""
    W = lin._strategy_block_start()
    prev = None
    with np.errstate(over="ignore", invalid="ignore"):
        for P in range(1, P_max + 1):
            W = lin._strategy_step(W, P - 1, lin.dt_s)
            rho = _rho(lin._assemble(W, P * lin.dt_s))
            if rho >= 1.0:
                return P - 1, prev, P, rho
            prev = rho
    return P_max, prev, 0, None


def _bisect_multiples(lin: LoopLinearisation, P_max: int) -> tuple:
    """As :func:`_scan_multiples`, by doubling then bisection on P (assumes one sign change)."""
    dt = lin.dt_s
    rho = {}

    def unstable(P: int) -> bool:
        rho[P] = lin.spectral_radius(P * dt)
        return rho[P] >= 1.0

    lo, hi = 0, 1
    while not unstable(hi):
        if hi == P_max:
            return P_max, rho[P_max], 0, None
        lo, hi = hi, min(2 * hi, P_max)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return lo, rho.get(lo), hi, rho[hi]


def _illinois(f, a: float, b: float, xtol: float, max_iter: int = 200) -> float:
    """A root of ``f`` in ``[a, b]`` (``f(a) < 0 <= f(b)``) to ``xtol``: regula falsi with the Illinois
    modification (Dowell and Jarratt, BIT 1971), bracketed and superlinear (order 1.44).

    In place of ``scipy.optimize.brentq`` because importing ``scipy.optimize`` costs about 0.6 s of every
    run's start, for the one root of the theory report; both reach ``xtol`` on this smooth ``log rho``
    in under a dozen evaluations.
    """
    fa, fb = f(a), f(b)
    side = 0
    for _ in range(max_iter):
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not a < c < b:  # rounding at the ends: fall back to bisection
            c = 0.5 * (a + b)
        fc = f(c)
        if fc < 0:
            a, fa = c, fc
            fb = 0.5 * fb if side == -1 else fb
            side = -1
        else:
            b, fb = c, fc
            fa = 0.5 * fa if side == 1 else fa
            side = 1
        if b - a <= xtol or fc == 0:
            break
    return float(c)
