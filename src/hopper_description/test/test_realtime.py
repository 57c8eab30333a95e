"""The loop thread's supervision: an exception in a period ends the loop, is reported once
with the thread's name and the error, and never passes unseen."""

import threading
import time

from hopper_description.realtime import PeriodicLoop, ThreadDeath, supervised


def test_a_period_that_raises_ends_the_loop_and_reports_once():
    periods, deaths = [], []

    def body():
        periods.append(1)
        if len(periods) == 5:
            raise ZeroDivisionError("a bad period")

    loop = PeriodicLoop(1e-3, body, on_death=deaths.append, name="control_loop")
    loop.start()
    t_end = time.monotonic() + 5.0
    while not deaths and time.monotonic() < t_end:
        time.sleep(0.01)
    time.sleep(0.05)
    assert len(deaths) == 1 and len(periods) == 5  # no period after the death
    d = deaths[0]
    assert isinstance(d, ThreadDeath) and d.thread == "control_loop"
    assert d.error == "ZeroDivisionError: a bad period" and "body" in d.where
    assert str(d) == "thread 'control_loop' died: ZeroDivisionError: a bad period"
    assert loop.died is d and loop.summary()["died"] == str(d)
    loop.stop()  # after a death: returns at once


def test_a_death_handler_may_stop_its_own_loop():
    """The handler runs in the dying thread: stopping the loop from there must not join it."""
    done = threading.Event()
    loop = None

    def on_death(_death):
        loop.stop()
        done.set()

    loop = PeriodicLoop(1e-3, lambda: 1 / 0, paced=False, on_death=on_death)
    loop.start()
    assert done.wait(5.0)


def test_supervised_passes_a_normal_return_through():
    deaths = []
    supervised("t", lambda: None, deaths.append)()
    assert deaths == []
