"""How the suite is spread over pytest-xdist workers (docs/testing.md): one module per worker at a
time, the longest modules first.

* ``make test`` runs ``--dist loadfile``: all tests of a module run on ONE worker, so a module's
  module-scoped fixtures (the bags, reports and fleets several tests check) are built once per
  session; with ``--dist load`` every worker that got one of the module's tests built them again
  (the fleet twice, ~11 s each). A session-scoped fixture of conftest.py (the Dask cluster) is
  built once as long as one module uses it.
* The modules run longest first (the LPT rule for parallel machines), so that no long module is
  left to start last on one worker while the other one idles: the expected seconds come from
  test/durations.txt (lines of pytest's ``--durations`` report; a test it does not list counts
  :data:`DEFAULT_SECONDS`). xdist hands the modules out in collection order
  (``--no-loadscope-reorder``), one at a time to whichever worker runs out of work first.

Plain functions of node ids and numbers (the hook is in conftest.py).
"""
from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

TEST_DIR: Path = Path(__file__).resolve().parent
#: Measured durations (pytest ``--durations`` lines: seconds, phase, node id); docs/testing.md says
#: how to refresh it.
DURATIONS_FILE: Path = TEST_DIR / "durations.txt"
#: Expected seconds of a test that test/durations.txt does not list (most tests take milliseconds).
DEFAULT_SECONDS = 0.05

_DURATION_LINE = re.compile(r"^\s*(\d+(?:\.\d+)?)s\s+(?:setup|call|teardown)\s+(\S+)\s*$")


def read_durations(text: str) -> dict[str, float]:
    """node id -> seconds (its setup, call and teardown added) from pytest's ``--durations`` lines;
    other lines are ignored."""
    seconds: dict[str, float] = {}
    for line in text.splitlines():
        found = _DURATION_LINE.match(line)
        if found:
            seconds[found.group(2)] = seconds.get(found.group(2), 0.0) + float(found.group(1))
    return seconds


def module_of(nodeid: str) -> str:
    """The test module of a node id (xdist's loadfile unit)."""
    return nodeid.split("::", 1)[0]


def longest_modules_first(nodeids: Sequence[str], seconds: Mapping[str, float]) -> list[int]:
    """The order (indices into ``nodeids``) that runs the modules longest first: a module's expected
    time is the sum of its tests' (``seconds``, else :data:`DEFAULT_SECONDS`); a module's tests keep
    their order (pytest's, which groups the variants of parametrized fixtures); modules of equal
    time keep their collection order."""
    members: dict[str, list[int]] = {}
    for index, nodeid in enumerate(nodeids):
        members.setdefault(module_of(nodeid), []).append(index)
    expected = {module: sum(seconds.get(nodeids[i], DEFAULT_SECONDS) for i in indices)
                for module, indices in members.items()}
    first = {module: indices[0] for module, indices in members.items()}
    order = sorted(members, key=lambda module: (-expected[module], first[module]))
    return [i for module in order for i in members[module]]
