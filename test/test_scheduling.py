"""test/scheduling.py, the order ``make test``'s xdist workers take the modules in: longest module
first, each module's tests together and in pytest's order (docs/testing.md)."""
from __future__ import annotations

import scheduling


def test_read_durations_adds_the_phases_and_ignores_other_lines() -> None:
    text = """# a comment
============================= slowest durations ==============================
11.94s setup    test/tools/test_fleet.py::test_cluster
4.83s call     test/tools/test_fleet.py::test_cluster
0.01s teardown test/tools/test_fleet.py::test_cluster
2.50s call     test/a.py::test_x[case04_test3-physical]
(12 durations < 0.005s hidden.  Use -vv to show these durations.)
"""
    seconds = scheduling.read_durations(text)
    assert seconds.keys() == {"test/tools/test_fleet.py::test_cluster", "test/a.py::test_x[case04_test3-physical]"}
    assert abs(seconds["test/tools/test_fleet.py::test_cluster"] - 16.78) < 1e-9


def test_longest_module_first_keeps_each_module_together_in_its_order() -> None:
    ids = ["test/a.py::t1", "test/a.py::t2", "test/b.py::t1", "test/c.py::t1", "test/c.py::t2[x]",
           "test/c.py::t2[y]", "test/d.py::t1"]
    seconds = {"test/a.py::t2": 3.0, "test/b.py::t1": 10.0, "test/c.py::t2[y]": 2.0, "test/c.py::t1": 2.0}
    order = [ids[i] for i in scheduling.longest_modules_first(ids, seconds)]
    # b 10 s, c 4.05 s (t2[x] unlisted: DEFAULT_SECONDS), a 3.05 s, d 0.05 s
    assert order == ["test/b.py::t1", "test/c.py::t1", "test/c.py::t2[x]", "test/c.py::t2[y]",
                     "test/a.py::t1", "test/a.py::t2", "test/d.py::t1"]
    # modules of equal expected time (nothing listed, one test each) keep their collection order
    singles = ["test/d.py::t1", "test/a.py::t1", "test/c.py::t1"]
    assert scheduling.longest_modules_first(singles, {}) == [0, 1, 2]
