"""report.html in a real browser: headless Chromium (Debian's ``chromium``, which ``make test``
installs: Makefile target ``browser``) loads the fleet page and a bag's page from disk, offline.

A harness page (written here, not part of the product) loads the report in an iframe and
reads the rendered DOM: the table's rows (bag names in order, against fleet.csv), that every
image finished loading with a non-zero natural size, that the bag links point at files that
exist, and that clicking the minimum-margin header sorts the rows. Chromium prints the
harness's DOM (--dump-dom), which the test parses. A screenshot of each page is kept in
build/artifacts/ (the CI artefact).
"""
from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
from bag_helpers import copy_bag, corrupt
from conftest import REPO_ROOT

from rover_stability.bag.thesis_bags import generate_bags
from rover_stability.tools import fleet
from rover_stability.tools.fleet_report import make_fleet_report, worst_first

ARTIFACTS = REPO_ROOT / "build" / "artifacts"

HARNESS = """<!DOCTYPE html><html><body>
<iframe id="f" src="{src}" width="1400" height="1000"></iframe>
<pre id="result">pending</pre>
<script>
function texts(table, col) {{
  return Array.prototype.map.call(table.tBodies[0].rows, function (r) {{ return r.cells[col].dataset.sort; }});
}}
var f = document.getElementById('f');
f.addEventListener('load', function () {{
  var out = {{}};
  try {{
    var d = f.contentDocument;
    var imgs = Array.prototype.slice.call(d.images);
    out.images = imgs.length;
    out.images_loaded = imgs.filter(function (i) {{ return i.complete && i.naturalWidth > 0; }}).length;
    var t = d.querySelector('table.sortable');
    var heads = Array.prototype.map.call(t.tHead.rows[0].cells, function (c) {{ return c.textContent; }});
    out.headers = heads;
    out.rows = Array.prototype.map.call(t.tBodies[0].rows, function (r) {{
      return Array.prototype.map.call(r.cells, function (c) {{ return c.textContent; }}); }});
    out.links = Array.prototype.map.call(t.querySelectorAll('a'), function (a) {{ return a.getAttribute('href'); }});
    var col = heads.indexOf('{sort_header}');
    out.sort_col = col;
    t.tHead.rows[0].cells[col].click();
    out.sorted_asc = texts(t, col);
    t.tHead.rows[0].cells[col].click();
    out.sorted_desc = texts(t, col);
  }} catch (e) {{ out.error = String(e); }}
  document.getElementById('result').textContent = JSON.stringify(out);
}});
</script></body></html>
"""


def chromium() -> str:
    for name in ("chromium", "chromium-headless-shell", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    pytest.fail("no headless Chromium: `make test` installs Debian's chromium (Makefile target browser)")


def _browser(args: list[str], tmp: Path) -> subprocess.CompletedProcess[str]:
    cmd = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
           "--no-first-run", "--disable-extensions", "--disable-background-networking",
           f"--user-data-dir={tmp / 'chromium-profile'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


def rendered(page: Path, sort_header: str, tmp: Path) -> dict[str, Any]:
    harness = tmp / f"harness_{page.parent.name}.html"
    harness.write_text(HARNESS.format(src=page.resolve().as_uri(), sort_header=sort_header), encoding="utf-8")
    result = _browser(["--allow-file-access-from-files", "--virtual-time-budget=20000", "--dump-dom",
                       harness.resolve().as_uri()], tmp)
    found = re.search(r'<pre id="result">(.*?)</pre>', result.stdout, re.DOTALL)
    assert found, result.stdout[-2000:] + result.stderr[-2000:]
    data = json.loads(html.unescape(found.group(1)))
    assert "error" not in data, data
    return data


def screenshot(page: Path, name: str, tmp: Path) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    target = ARTIFACTS / name
    target.unlink(missing_ok=True)
    result = _browser([f"--screenshot={target}", "--window-size=1400,2000", "--virtual-time-budget=10000",
                       page.resolve().as_uri()], tmp)
    assert target.is_file() and target.stat().st_size > 10_000, result.stderr[-2000:]
    return target


@pytest.fixture(scope="module")
def fleet_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("html")
    bags = root / "bags"
    bags.mkdir()
    for name, start, end in (("case04_test3", 110.0, 126.0), ("case01_test1", 0.0, 5.0)):
        generate_bags(root / f"gen_{name}", rate_hz=20.0, names=[name], start=start, end=end)
        (root / f"gen_{name}" / name).rename(bags / name)
    bad = copy_bag(bags / "case01_test1", bags / "broken")
    corrupt(bad, start_fraction=0.2, length=20000)
    out = root / "out"
    fleet.evaluate_fleet([bags], out, jobs=1)
    make_fleet_report(out)
    return out


def test_fleet_page_in_chromium(fleet_report: Path, tmp_path: Path) -> None:
    page = fleet_report / "report.html"
    data = rendered(page, "min margin (N·m)", tmp_path)
    expected = [r["bag"] for r in worst_first(fleet.read_fleet_csv(fleet_report / fleet.FLEET_CSV))]
    assert [row[0] for row in data["rows"]] == expected == ["broken", "case04_test3", "case01_test1"]
    assert data["headers"][0] == "bag" and "tipping samples" in data["headers"]
    assert "failed" not in data["rows"][1] and data["rows"][0][-1] != "—"   # the error is shown
    assert data["images"] == 2 and data["images_loaded"] == 2
    for link in data["links"]:
        assert (fleet_report / link).is_file(), link
    assert len(data["links"]) == 4   # report + summary of each evaluated bag
    asc = [float(x) for x in data["sorted_asc"] if x != ""]
    assert asc == sorted(asc) and data["sorted_asc"][-1] == ""       # the failed bag's empty cell last
    desc = [float(x) for x in data["sorted_desc"] if x != ""]
    assert desc == sorted(desc, reverse=True) and data["sorted_desc"][-1] == ""
    screenshot(page, "fleet_report.png", tmp_path)


def test_bag_page_in_chromium(fleet_report: Path, tmp_path: Path) -> None:
    page = fleet_report / "case04_test3" / "report" / "report.html"
    data = rendered(page, "min margin (N·m)", tmp_path)
    assert [row[0] for row in data["rows"]] == ["case04_test3"]
    assert data["images"] >= 6 and data["images_loaded"] == data["images"]
    assert "summary.md" in data["links"] or not data["links"]
    screenshot(page, "bag_report.png", tmp_path)
