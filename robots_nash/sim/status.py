"""What the compiled loop returns: the statuses of :func:`robots_nash.sim.loop.advance`.

The loop returns a plain integer (compiled code returns ints); :meth:`Status.of` turns it into
a :class:`Status` and refuses a number no status has, so a new status code that the driver does
not know stops the run with an error instead of looping. The named sets say what the driver
does with each.
"""
from __future__ import annotations

from enum import IntEnum

__all__ = ["GROW", "HOOKS", "STOPPED", "Status"]


class Status(IntEnum):
    """The loop's statuses.

    ``RUNNING``: reached the step asked for; ``FINISHED``: the last step was recorded;
    ``DIVERGED``: the state was not finite or beyond the bound (or the plant raised its alarm);
    ``EVENTS_FULL`` / ``QUEUE_FULL`` / ``GRAPH_FULL``: grow that buffer and call again;
    ``NEED_*``: call that object's Python hook and call again; ``AT_CONTROL``: paused just before
    eq. ``dsur`` as asked.
    """

    RUNNING = 0
    FINISHED = 1
    DIVERGED = 2
    EVENTS_FULL = 3
    NEED_DECISION = 4
    NEED_GRADIENT = 5
    NEED_SCHEME_ADVANCE = 6
    NEED_PLANT_STEP = 7
    QUEUE_FULL = 8
    AT_CONTROL = 9
    GRAPH_FULL = 10

    @classmethod
    def of(cls, code: int) -> Status:
        """``Status(code)``, or RuntimeError for a code no status has (a loop this driver does not know)."""
        try:
            return cls(int(code))
        except ValueError:
            raise RuntimeError(f"the compiled loop returned status {int(code)}, which no Status has: "
                               "the loop and its driver are out of step (reinstall robots_nash)") from None


#: Statuses after which a Python object's hook is called.
HOOKS = frozenset({Status.NEED_DECISION, Status.NEED_GRADIENT, Status.NEED_SCHEME_ADVANCE, Status.NEED_PLANT_STEP})
#: Statuses after which a buffer grows and the loop is called again.
GROW = frozenset({Status.EVENTS_FULL, Status.QUEUE_FULL, Status.GRAPH_FULL})
#: Statuses that end a call of the driver.
STOPPED = frozenset({Status.RUNNING, Status.FINISHED, Status.DIVERGED, Status.AT_CONTROL})
