"""The whole suite's conftest.

Its presence puts tests/ on sys.path (pytest's default "prepend" import mode adds the directory
of every conftest.py), so that every test directory can import the helpers shared across
directories, such as daemon_helpers.

Hypothesis's own clock checks are off: its per-example deadline (200 ms by default) and its
"too slow" health check judge how fast the machine is, not whether a property holds, and a busy
machine fails them; timing belongs in the perf tests.
"""

from hypothesis import HealthCheck, settings

settings.register_profile("darwind", deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("darwind")
