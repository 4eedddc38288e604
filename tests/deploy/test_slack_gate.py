"""The slack gate: background work waits while a control step runs, starts a call only when its
measured time fits before the next step, and never waits on a gate nobody will open."""

from __future__ import annotations

import multiprocessing as mp
import threading
import time

from deploy.slack_gate import HELD, OPEN, SlackGate, SliceClock


def _waiter(gate: SlackGate, need_s: float) -> tuple[threading.Thread, threading.Event]:
    started = threading.Event()

    def run() -> None:
        gate.wait_to_run(need_s)
        started.set()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, started


def test_work_waits_while_a_step_holds_the_gate():
    gate = SlackGate(mp.get_context("spawn"))
    assert gate.until == OPEN  # nothing runs until a step holds it
    gate.hold()
    assert gate.until == HELD
    thread, started = _waiter(gate, 0.0)
    assert not started.wait(0.3)
    gate.open()
    assert started.wait(5.0)
    thread.join()


def test_a_call_starts_only_if_it_fits_before_the_next_step():
    gate = SlackGate(mp.get_context("spawn"))
    gate.open_until(time.monotonic() + 0.4)
    thread, started = _waiter(gate, 0.1)  # fits: starts at once
    assert started.wait(5.0)
    # a window 10 s long, most of it past by the time a 9 s call asks: it waits for the next
    gate.open_until(time.monotonic() + 10.0)
    thread, started = _waiter(gate, 0.05)
    assert started.wait(5.0)
    gate.hold()
    gate.open_until(time.monotonic() + 0.3)  # the worker first sees this window ...
    time.sleep(0.2)  # ... later than it opened: 0.1 s of it left for a 0.25 s call
    thread, started = _waiter(gate, 0.25)
    assert not started.wait(0.5)  # neither fits nor is longer than the window: the next one
    gate.open()
    assert started.wait(5.0)


def test_a_call_longer_than_any_window_starts_at_the_window_s_opening():
    gate = SlackGate(mp.get_context("spawn"))
    gate.hold()
    thread, started = _waiter(gate, 30.0)
    assert not started.wait(0.2)
    gate.open_until(time.monotonic() + 2.0)  # 2 s of slack can never hold a 30 s call
    assert started.wait(1.0)


def test_a_call_longer_than_any_window_that_comes_late_waits_for_the_next_opening():
    gate = SlackGate(mp.get_context("spawn"))
    gate.open_until(time.monotonic() + 1.0)
    time.sleep(0.1)
    thread, started = _waiter(gate, 30.0)
    assert not started.wait(0.3)
    gate.hold()
    gate.open_until(time.monotonic() + 1.0)
    assert started.wait(1.0)


def test_a_step_that_overran_leaves_no_slack():
    gate = SlackGate(mp.get_context("spawn"))
    gate.open_until(time.monotonic() - 0.01)  # the next step is already due
    thread, started = _waiter(gate, 30.0)
    assert not started.wait(0.3)
    gate.open()
    assert started.wait(5.0)


def test_the_wait_ends_when_the_loop_is_gone():
    gate = SlackGate(mp.get_context("spawn"))
    gate.hold()
    assert gate.wait_to_run(0.0, alive=lambda: False) >= 0.0  # returns instead of waiting forever


def test_the_slice_clock_keeps_each_call_s_time_and_the_waits_apart():
    gate = SlackGate(mp.get_context("spawn"))
    clock = SliceClock(gate)
    clock.begin()
    for _ in range(3):
        clock.pause_point()
        time.sleep(0.02)
    clock.end()
    assert sorted(clock.last_s) == [0, 1, 2] and min(clock.last_s.values()) >= 0.02
    gate.hold()
    opener = threading.Timer(0.3, gate.open)
    opener.start()
    clock.begin()
    clock.pause_point()  # held: waits until the timer opens the gate
    clock.end()
    opener.join()
    assert clock.waited_s >= 0.2
