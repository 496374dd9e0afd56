"""The batch driver of :mod:`robots_nash.env.vector`: many teams stepped in one compiled call.

Each team is a :class:`~robots_nash.sim.simulation.Simulation`. :func:`step_teams` calls the one
loop, ``robots_nash.sim.loop._advance``, once per team with that team's own argument tuple
(:meth:`Simulation.loop_arguments <robots_nash.sim.simulation.Simulation.loop_arguments>`),
held in a numba typed List: the driver unpacks the tuple as it is, so an argument added to the
loop reaches it through ``loop_arguments`` alone. It reads each tuple in place (borrowed, no
reference taken) and calls the loop's twin compiled without reference counts,
:data:`_ADVANCE_UNOWNED`: the same source, hence the same results bit for bit, minus the
reference counts of the tuple's arrays, which cost more than the loop's own work at N = 8.
No equation is computed here: the actions are
written where :meth:`Simulation.set_controls` writes them (the control override), the loop
pauses where :meth:`Simulation.step_to_control` pauses it, and the observation copies what the
views of :class:`~robots_nash.env.parallel.RobotsNashParallelEnv` read.

An observation row is agent i's Dict observation flattened as ``gymnasium.spaces.flatten``
does it (keys in sorted order): ``broadcast`` (W), ``consensus`` (W), ``cost`` (m),
``estimates`` (W), ``eta`` (1), ``position`` (n), ``received`` (D W, the rows of its
in-neighbours, zeros past its in-degree d_i), ``time_s`` (1), ``velocity`` (n), with W = N n and
D the largest in-degree (:data:`OBS_FIELDS`, :func:`obs_layout`).
"""
from __future__ import annotations

import types
from typing import NamedTuple

import numba
import numpy as np
from llvmlite import ir
from numba.extending import intrinsic

try:  # numba internals (checked on numba 0.68): without them the batch takes the plain fetch and call
    from numba.core import cgutils
    from numba.typed.listobject import _container_get_data
except ImportError:  # pragma: no cover (a numba that moved them)
    cgutils = _container_get_data = None

from ..model.compiled import njit
from ..sim import loop as L
from ..sim import phases as ph
from ..sim.forms import Counter, Params, Store

__all__ = ["OBS_FIELDS", "TeamView", "obs_layout", "observe_team", "restore", "start_team", "step_teams", "team_view"]

#: The observation's fields in the order of a flat row (that of ``gymnasium.spaces.flatten``).
OBS_FIELDS = ("broadcast", "consensus", "cost", "estimates", "eta", "position", "received", "time_s", "velocity")
_STEP, _PAUSE = Counter.STEP, Counter.PAUSE
_AT_CONTROL, _FINISHED, _DIVERGED = L.AT_CONTROL, L.FINISHED, L.DIVERGED


class TeamView(NamedTuple):
    """The live arrays of one team that an observation and an action touch (no copies).

    Attributes
    ----------
    x, v : (N, n) the strategies and velocities the loop read at this step (``Work.x``, ``Work.v``)
    par, store : the run's :class:`~robots_nash.sim.forms.Params` and estimate store
    Xbuf : (N, W) scratch for the materialised estimates
    Xh, C : (N, W) ``xh^i`` and the consensus terms (``Net.Xh``, ``Net.C``)
    R : (K, W) where ``received`` rows come from: ``Net.Xh`` (perfect network) or ``Net.R``
    ridx : (N, D) int64 the row of ``R`` of each of agent i's in-neighbours, -1 past d_i
    eta : (N,) ``eta_i`` (the scheme form's)
    cost : (N, m) each agent's cost coefficients
    counts : (N,) int64 broadcasts so far (``Work.counts``)
    ov_u : (N, n) the control override (``Work.ov_u``)
    ctr : the loop counters
    dt : float, the step (s)
    gap : int, columns left between ``eta`` and ``position`` (a wheeled robot's ``heading``, written by
        :class:`~robots_nash.env.vector.RobotsNashVectorEnv`)
    """

    x: np.ndarray
    v: np.ndarray
    par: Params
    store: Store
    Xbuf: np.ndarray
    Xh: np.ndarray
    C: np.ndarray
    R: np.ndarray
    ridx: np.ndarray
    eta: np.ndarray
    cost: np.ndarray
    counts: np.ndarray
    ov_u: np.ndarray
    ctr: np.ndarray
    dt: float
    gap: int = 0


def obs_layout(N: int, n: int, m: int, D: int, extra: dict[str, int] | None = None) -> dict[str, slice]:
    """Where each of :data:`OBS_FIELDS` lies in a flat observation row (N agents, dimension n,
    m cost coefficients, largest in-degree D), and the ``extra`` fields of a wheeled robot (name ->
    size: ``heading`` 1, ``wheel_speeds`` 2, :func:`~robots_nash.env.parallel.wheel_observations`),
    all in sorted order as ``gymnasium.spaces.flatten`` lays out the Dict observation."""
    W = N * n
    sizes = {"broadcast": W, "consensus": W, "cost": m, "estimates": W, "eta": 1, "position": n,
             "received": D * W, "time_s": 1, "velocity": n, **(extra or {})}
    out, k = {}, 0
    for name in sorted(sizes):
        out[name] = slice(k, k + sizes[name])
        k += sizes[name]
    return out


def team_view(sim, ridx: np.ndarray, cost: np.ndarray, gap: int = 0) -> TeamView:
    """The :class:`TeamView` of ``sim`` now (renew it after a reset or a grown buffer). Reads the
    state the loop steps (``sim._work``, ``_net``, ``_store``, ``_scheme_form``): the env and the
    loop share these arrays."""
    w, net = sim._work, sim._net
    return TeamView(w.x, w.v, sim._par, sim._store, np.empty_like(net.Xh), net.Xh, net.C,
                    net.R if net.faulty else net.Xh, ridx, sim._scheme_form.eta, cost, w.counts, w.ov_u, sim._ctr,
                    float(sim.dt_s), int(gap))


@njit
def _copy(src, out, k):
    for c in range(src.size):
        out[k + c] = src[c]
    return k + src.size


@njit
def _observe(view, obs, pos, counts):
    """Every agent's flat observation row into ``obs`` (N, obs_dim), ``x`` into ``pos``, the
    broadcast counts into ``counts`` (the layout of :func:`obs_layout`)."""
    x, v, X, ridx = view.x, view.v, view.Xbuf, view.ridx
    s = view.ctr[_STEP]
    ph.materialise_rows(s, view.par, view.store, x, X)
    N, n = x.shape
    W = N * n
    t = s * view.dt
    for i in range(N):
        o = obs[i]
        k = _copy(view.Xh[i], o, 0)
        k = _copy(view.C[i], o, k)
        k = _copy(view.cost[i], o, k)
        for c in range(W):  # estimates, own entries the true strategies (as Simulation.estimates)
            o[k + c] = X[i, c]
        for a in range(n):
            o[k + i * n + a] = x[i, a]
        k += W
        o[k] = view.eta[i]
        k = _copy(x[i], o, k + 1 + view.gap)
        for d in range(ridx.shape[1]):
            r = ridx[i, d]
            for c in range(W):
                o[k + c] = view.R[r, c] if r >= 0 else 0.0
            k += W
        o[k] = t
        _copy(v[i], o, k + 1)
        for a in range(n):
            pos[i, a] = x[i, a]
        counts[i] = view.counts[i]


@njit
def observe_team(views, b, obs, pos, counts):
    """:func:`_observe` of team ``b`` into row ``b`` of the batch arrays."""
    _observe(views[b], obs[b], pos[b], counts[b])


def _unowned(dispatcher):
    """``dispatcher``'s function compiled again without reference counting (numba's ``_nrt=False``),
    cached under its own name (``<name>_unowned``: numba keys a cache by the function's name and
    signature, not by its flags).

    The same source, a second compiled form: no operation differs but the reference counts, so
    results are bit-identical. Only for a caller that keeps every argument alive while it runs.
    """
    py = dispatcher.py_func
    twin = types.FunctionType(py.__code__, py.__globals__, f"{py.__name__}_unowned", py.__defaults__,
                              py.__closure__)
    twin.__qualname__, twin.__doc__ = f"{py.__qualname__}_unowned", py.__doc__
    try:
        return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", _nrt=False)(twin)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(cache=False, nogil=True, fastmath=False, error_model="numpy", _nrt=False)(twin)
    except (KeyError, TypeError):  # pragma: no cover (a numba without the private _nrt flag)
        return dispatcher


#: The one loop, ``robots_nash.sim.loop._advance``, and the observation, without reference counting.
#: A call of ``_advance`` takes and drops a reference to each array of its arguments (77 at N = 8,
#: one atomic operation each way): with the arguments held by the Lists of :func:`step_teams`, that
#: was a third of the batch step (measured, ``scripts/bench_vector_env.py``), and the observation's
#: another seventh. Neither allocates, and their callees return numbers only: no reference is left
#: to count.
_ADVANCE_UNOWNED = _unowned(L._advance)
_OBSERVE_UNOWNED = _unowned(_observe)


def _resolve(typingctx, forms, argtys):
    """``(dispatcher, signature)`` of the first of ``forms`` (the unowned twin, then the function
    itself) that compiles for ``argtys``: a phase that would need reference counting makes numba
    refuse the twin while compiling it, and the ordinary form runs instead."""
    for k, f in enumerate(forms):
        try:
            return f, typingctx.resolve_function_type(typingctx.resolve_value_type(f), argtys, {})
        except Exception:  # numba's compile errors share no base class
            if k == len(forms) - 1:
                raise
    raise AssertionError("no forms")  # pragma: no cover


def _borrowed(context, builder, list_ty, lst, index):
    """Item ``index`` of a typed List read in place, with no reference taken (``lst[index]`` copies
    it out and takes, then drops, a reference to each of its arrays; the List keeps them alive)."""
    ptr_ty = ir.IntType(8).as_pointer()
    base_ptr = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ptr_ty, [ptr_ty]),
                                              "numba_list_base_ptr")
    base = builder.call(base_ptr, [_container_get_data(context, builder, list_ty, lst)])
    item_ty = list_ty.item_type
    ptr = cgutils.gep(builder, builder.bitcast(base, context.get_data_type(item_ty).as_pointer()), index)
    return context.data_model_manager[item_ty].load_from_data_pointer(builder, ptr)


def _call(context, builder, f, argtys, args):
    """The ordinary call of ``f``'s compiled specialisation for ``argtys``."""
    cres = f.overloads[argtys]
    context.add_linking_libs([cres.library])
    fn = context.declare_function(builder.module, cres.fndesc)
    status, out = context.call_conv.call_function(builder, fn, cres.fndesc.restype, cres.fndesc.argtypes, args)
    with cgutils.if_unlikely(builder, status.is_error):
        context.call_conv.return_status_propagate(builder, status)
    return out


@intrinsic
def _advance_team(typingctx, teams, b):
    """The loop called with the items of ``teams[b]``, borrowed (:func:`_borrowed`)."""
    argtys = tuple(teams.item_type.types)
    loop, loop_sig = _resolve(typingctx, (_ADVANCE_UNOWNED, L._advance), argtys)

    def codegen(context, builder, sig, args):
        item = _borrowed(context, builder, sig.args[0], *args)
        return _call(context, builder, loop, argtys, cgutils.unpack_tuple(builder, item, len(argtys)))

    return loop_sig.return_type(teams, b), codegen


@intrinsic
def _observe_row(typingctx, views, b, obs, pos, counts):
    """:func:`_observe` of ``views[b]``, borrowed (:func:`_borrowed`), into ``obs``, ``pos``, ``counts``."""
    argtys = (views.item_type, obs, pos, counts)
    f, f_sig = _resolve(typingctx, (_OBSERVE_UNOWNED, _observe), argtys)

    def codegen(context, builder, sig, args):
        return _call(context, builder, f, argtys, [_borrowed(context, builder, sig.args[0], *args[:2]), *args[2:]])

    return f_sig.return_type(views, b, obs, pos, counts), codegen


if _container_get_data is None:  # pragma: no cover (see the imports)
    @njit
    def _advance_team(teams, b):
        return L._advance(*teams[b])

    @njit
    def _observe_row(views, b, obs, pos, counts):
        _observe(views[b], obs, pos, counts)


@njit
def step_teams(teams, views, actions, lo, hi, gain, obs, pos, counts, status):
    """One environment step of every team: hold ``clip(actions[b], lo, hi) * gain`` (the control
    override) over this step, run the loop through the next communication instant (the pause of
    ``step_to_control(1)``) and observe.

    Parameters
    ----------
    teams : typed List of tuples
        Each team's :meth:`~robots_nash.sim.simulation.Simulation.loop_arguments` (``s_end`` past
        the horizon: the pause ``ctr[PAUSE]`` stops the loop).
    views : typed List of TeamView
    actions : (B, N, n) float64
    lo, hi, gain : float
        The action box and its scale (normalised: -1, 1, ``max_accel_m_s2``; physical: -L, L, 1).
    obs, pos, counts, status : (B, N, obs_dim), (B, N, n), (B, N) int64, (B,) int64, outputs
        ``status[b]`` is the loop's status; a team whose status is none of ``AT_CONTROL``,
        ``FINISHED``, ``DIVERGED`` (a buffer to grow, a Python hook) is not observed: the caller
        finishes its step in Python (``Simulation.step_to_control(0)``) and observes it.
    """
    for b in range(len(teams)):
        view = views[b]
        u, a = view.ov_u, actions[b]
        for i in range(u.shape[0]):
            for c in range(u.shape[1]):
                u[i, c] = min(max(a[i, c], lo), hi) * gain
        ctr = view.ctr
        ctr[_PAUSE] = ctr[_STEP] + 2
        st = _advance_team(teams, b)
        status[b] = st
        if st == _AT_CONTROL or st == _FINISHED or st == _DIVERGED:
            _observe_row(views, b, obs[b], pos[b], counts[b])


@njit
def start_team(teams, views, b, obs, pos, counts):
    """Team ``b``'s first phase after a restart in place (:mod:`robots_nash.env.restart`): the loop
    from t = 0 through the first communication instant, paused there as ``step_to_control(0)``
    pauses it, and observed into row ``b``. Returns the loop's status: anything but ``AT_CONTROL``
    (a buffer to grow, a Python hook) leaves the team for the Simulation to finish."""
    ctr = views[b].ctr
    ctr[_PAUSE] = ctr[_STEP] + 1
    st = _advance_team(teams, b)
    if st == _AT_CONTROL:
        ctr[_PAUSE] = 0
        _observe_row(views, b, obs[b], pos[b], counts[b])
    return st


@njit
def restore(live, saved):
    """``live[k][:] = saved[k]`` for every pair of flat arrays (of one dtype) of two typed Lists."""
    for k in range(len(live)):
        dst, src = live[k], saved[k]
        for c in range(src.size):
            dst[c] = src[c]
