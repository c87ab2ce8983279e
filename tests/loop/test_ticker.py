"""The loop's ticker keeps absolute deadlines: no drift, overruns counted, no catch-up bursts."""

from darwind.ticker import Ticker


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        assert dt > 0
        self.now += dt + 0.0001  # every wake-up 100 us late


def test_deadlines_do_not_drift_with_late_wakeups():
    clock = FakeClock()
    t = Ticker(0.008, clock=clock, sleep=clock.sleep)
    for _ in range(1000):
        t.wait()
        clock.now += 0.002  # work
    # after 1000 cycles the deadline is exactly start + 1000 periods, not 1000 * (period + late)
    assert abs(t.deadline - (100.0 + 1000 * 0.008)) < 1e-9
    assert abs(t.lateness - 0.0001) < 1e-9
    assert t.overruns == 0 and t.skipped == 0


def test_long_cycle_counts_overrun_and_skips_without_burst():
    clock = FakeClock()
    t = Ticker(0.008, clock=clock, sleep=clock.sleep)
    t.wait()
    clock.now += 0.030  # a cycle that took almost four periods
    woke = t.wait()
    # deadlines 8 and 16 ms later were dropped; the one 24 ms later runs now, late
    assert t.overruns == 1 and t.skipped == 2
    # the next deadline is the first one still in the future: it is slept for, not run at once
    before = clock.now
    t.wait()
    assert clock.now > before
    assert t.deadline > woke


def test_slightly_late_cycle_runs_at_once_then_back_on_schedule():
    clock = FakeClock()
    t = Ticker(0.008, clock=clock, sleep=clock.sleep)
    t.wait()
    clock.now += 0.009  # ran 1 ms past the next deadline
    t.wait()
    assert t.overruns == 1 and t.skipped == 0
    assert abs(t.lateness - (0.009 + 0.0001 - 0.008)) < 1e-9
    t.wait()
    assert abs(t.deadline - (100.0 + 3 * 0.008)) < 1e-9
