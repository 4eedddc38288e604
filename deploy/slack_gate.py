"""Background work in the control loop's slack only: between one control step's end and the
next one's start, never during a step.

    gate = SlackGate(multiprocessing.get_context("spawn"))   # made by the loop's process
    gate.hold()                   # the loop: a control step starts
    gate.open_until(t_next)       # the loop: the step is done; the next starts at t_next
    gate.open()                   # the loop waits for the work (or no step runs): go on
    slices = SliceClock(gate)     # the worker, per piece of work:
    slices.begin(); ...; slices.pause_point(); <a network call>; ...; slices.end()

Why: on two cores a prediction beside a control step took a core from the step's perception,
and the steps it overlapped ran up to 1.8x slower. That, not any wait for a chunk, held the
loop's p95 step time at 1.4-1.9x its median (docs/status.md, issue 18). A low niceness does
not stop it: the step's own two threads leave a core idle part of the time, a niced process
takes it, and the step's second thread then finds it busy. The gate lets the worker run only
when no step runs. It also lets a network call start only when its time, as last measured,
fits before the next step. The loop publishes when that step starts: a paced loop's next step
starts one control period after this one did.

The schedule stays as it was (deploy/planner.py): a chunk is spliced in at its planned step.
If it is late there, the loop opens the gate and waits. So which actions run never depends on
the gate, and the gate only moves time from the steps into the slack. The gate is one double
in shared memory (an aligned 8-byte store, atomic on the machines torch runs on), so holding
and opening it costs the loop nothing.
"""

from __future__ import annotations

import math
import time

HELD = 0.0  # a control step runs: the worker waits at its next pause point
OPEN = math.inf  # no step is due (between trials, or the loop waits for the worker)
POLL_S = 0.0005
MARGIN = 1.25  # a call's estimate: its last time x MARGIN + MARGIN_S
MARGIN_S = 0.0005
OPENING_S = 0.003  # "at a window's opening": this soon after the loop opened it


class SlackGate:
    """When background work may run: a time on the monotonic clock (time.monotonic, one clock
    for every process on the machine) up to which it may run, HELD, or OPEN."""

    def __init__(self, ctx) -> None:
        self._until = ctx.Value("d", OPEN, lock=False)
        self._opened = ctx.Value("d", 0.0, lock=False)  # when the loop opened the current window

    # the loop's side
    def hold(self) -> None:
        self._until.value = HELD

    def open_until(self, t_monotonic: float) -> None:
        self._opened.value = time.monotonic()
        self._until.value = max(float(t_monotonic), HELD + 1e-9)

    def open(self) -> None:
        self._until.value = OPEN

    @property
    def until(self) -> float:
        return self._until.value

    # the worker's side
    def wait_to_run(self, need_s: float, alive=lambda: True) -> float:
        """Block until `need_s` seconds of work fit before the slack ends; the seconds waited.

        Work longer than a whole slack window starts at a window's opening (within
        OPENING_S), so it fits as well as it can; a late chunk opens the gate anyway.
        ``alive()`` is asked every ~0.1 s of waiting; False (the loop's process is gone) stops
        the wait.
        """
        t0, checks = time.monotonic(), 0
        while True:
            until, now = self._until.value, time.monotonic()
            if until > HELD and now + need_s <= until:
                return now - t0
            opened = self._opened.value
            if now < until and need_s > until - opened and now - opened <= OPENING_S:
                return now - t0
            checks += 1
            if checks % 200 == 0 and not alive():
                return now - t0
            time.sleep(POLL_S)


class SliceClock:
    """A worker's pause points through the gate: each network call waits until its last
    measured time fits in the slack (the first time it runs, it just waits for slack)."""

    def __init__(self, gate: SlackGate | None, alive=lambda: True) -> None:
        self.gate, self.alive = gate, alive
        self.last_s: dict[int, float] = {}  # the i-th call of a prediction: its last time
        self.waited_s = 0.0
        self._i, self._t = -1, 0.0

    def begin(self) -> None:
        self.waited_s, self._i, self._t = 0.0, -1, time.monotonic()

    def pause_point(self) -> None:
        """Called before each network call: closes the previous call's time, waits for slack."""
        self._close_slice()
        self._i += 1
        if self.gate is not None:
            need = self.last_s.get(self._i, 0.0) * MARGIN + MARGIN_S
            self.waited_s += self.gate.wait_to_run(need, self.alive)
        self._t = time.monotonic()

    def end(self) -> None:
        self._close_slice()

    def _close_slice(self) -> None:
        if self._i >= 0:
            self.last_s[self._i] = time.monotonic() - self._t
