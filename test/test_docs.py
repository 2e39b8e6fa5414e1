"""The README and docs/: the generated reference is up to date with its sources, the README fits
on a page, no paragraph is written twice, every relative link resolves, and the tables' sources
agree with the code they describe."""
from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest
from conftest import REPO_ROOT

DOCS = REPO_ROOT / "docs"
README = REPO_ROOT / "README.md"


def _reference_docs() -> ModuleType:
    spec = importlib.util.spec_from_file_location("reference_docs", REPO_ROOT / "tools" / "reference_docs.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("reference_docs", module)
    spec.loader.exec_module(module)
    return module


def _documents() -> list[Path]:
    return [README, *sorted(p for p in DOCS.rglob("*.md"))]


def test_reference_is_generated_from_its_sources() -> None:
    text = _reference_docs().render(REPO_ROOT)
    current = (DOCS / "reference.md").read_text(encoding="utf-8")
    assert current == text, "docs/reference.md is out of date: run `make docs`"


def test_readme_fits_on_a_page() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines (at most 150)"


def _paragraphs(text: str) -> list[str]:
    """Blocks between blank lines, outside code fences, whitespace-normalised; one-line blocks
    (headings, single table rows, short notes) are left out."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    blocks = [b.strip() for b in re.split(r"\n\s*\n", text)]
    return [" ".join(b.split()) for b in blocks if b.count("\n") >= 1]


def test_no_paragraph_is_written_twice() -> None:
    seen: dict[str, str] = {}
    twice = []
    for path in _documents():
        for para in _paragraphs(path.read_text(encoding="utf-8")):
            where = str(path.relative_to(REPO_ROOT))
            if para in seen:
                twice.append(f"{seen[para]} and {where}: {para[:80]}...")
            seen.setdefault(para, where)
    assert not twice, "\n".join(twice)


def test_no_row_of_a_table_is_written_twice() -> None:
    """(The merge defect of the old README: a /diagnostics row twice in the topic table.)"""
    for path in _documents():
        tables: list[list[str]] = [[]]
        for line in path.read_text(encoding="utf-8").splitlines():
            if line.startswith("|"):
                tables[-1].append(line)
            elif tables[-1]:
                tables.append([])
        for rows in tables:
            body = rows[2:]                      # after the header and its separator
            dup = sorted({r for r in body if body.count(r) > 1})
            assert not dup, f"{path.name}: {dup[:3]}"


@pytest.mark.parametrize("path", _documents(), ids=lambda p: str(p.relative_to(REPO_ROOT)))
def test_relative_links_resolve(path: Path) -> None:
    text = re.sub(r"```.*?```", "", path.read_text(encoding="utf-8"), flags=re.S)
    broken = []
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" in target or target.startswith("mailto:"):
            continue
        if not (path.parent / target).exists():
            broken.append(target)
    assert not broken, f"{path.name}: links to missing files {broken}"


def test_topic_table_matches_the_outputs() -> None:
    from rover_stability.results.messages import OUTPUT_TOPICS
    from rover_stability.results.topics import MONITOR_TOPICS, Direction

    published = {t.name: t.type for t in MONITOR_TOPICS if t.direction == Direction.PUBLISHED}
    for topic, msg_type in OUTPUT_TOPICS.values():
        assert published.get(topic) == msg_type, topic
    order = [t.name for t in MONITOR_TOPICS if t.name in {tp for tp, _ in OUTPUT_TOPICS.values()}]
    assert order == [tp for tp, _ in OUTPUT_TOPICS.values()], "the table's outputs in publish order"


def test_every_csv_column_is_documented() -> None:
    from rover_stability.results import table

    columns = table.COLUMNS + table.OPTIONAL_COLUMNS
    assert set(table.COLUMN_DOCS) == set(columns)


def test_parameter_errors_name_values_as_a_user_types_them() -> None:
    from rover_stability.pipeline import monitor_settings as ms

    values = {s.name: s.default for s in ms.SPECS}
    values["terrain_source"] = "elevation"
    with pytest.raises(ms.ParameterValueError) as err:
        ms.settings_from_values(values)
    text = str(err.value)
    assert "must be one of topic, support_plane, grid_map, auto;" in text, text
    assert "<" not in text and "TerrainSource" not in text, text


def _defined_names() -> tuple[dict[str, list[set[str]]], dict[str, list[set[str]]]]:
    """From the package's source (ast, nothing imported): per module stem the names its top level
    defines or imports, per class name the members its body defines or its methods assign on self."""
    import ast

    modules: dict[str, list[set[str]]] = {}
    classes: dict[str, list[set[str]]] = {}
    for path in (REPO_ROOT / "rover_stability").rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top: set[str] = set()
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                top.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                top.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                top.update((a.asname or a.name).split(".")[0] for a in node.names)
            if isinstance(node, ast.ClassDef):
                members: set[str] = set()
                for n in ast.walk(node):
                    if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                        members.add(n.name)
                    elif isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name):
                        members.add(n.target.id)
                    elif isinstance(n, ast.Assign):
                        members.update(t.id for t in n.targets if isinstance(t, ast.Name))
                    elif (isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store)
                          and isinstance(n.value, ast.Name) and n.value.id == "self"):
                        members.add(n.attr)
                classes.setdefault(node.name, []).append(members)
        modules.setdefault(path.stem, []).append(top)
    return modules, classes


#: A backticked code reference: [dir/]module.name[.member][()] or Class.member[()].
_CODE_REFERENCE = re.compile(r"^(?:[a-z_]+/)*([A-Za-z_]\w*)\.([A-Za-z_]\w*)(?:\.([A-Za-z_]\w*))?(?:\(\))?$")
_FILE_ENDINGS = frozenset(("py", "md", "html", "msg", "yaml", "json", "csv", "txt", "toml", "mcap", "srv"))


def test_code_names_in_the_docs_exist() -> None:
    """Every backticked `module.name` (a module of the package by its file name, e.g.
    `batch._stamp_guard`, `pipeline/known_kernel.known_rows`) and `Class.member` in the docs and
    the README names something the package's source defines (a stale name: the doc describes code
    that is gone). Names of neither a module nor a class of the package are not checked."""
    modules, classes = _defined_names()
    stale = []
    for path in _documents():
        for span in re.findall(r"`([^`\n]+)`", path.read_text(encoding="utf-8")):
            ref = _CODE_REFERENCE.match(span.strip())
            if ref is None or ref.group(2) in _FILE_ENDINGS:
                continue
            first, second, third = ref.groups()
            if first in modules:
                found = any(second in top for top in modules[first])
                if found and third and second in classes:
                    found = any(third in members for members in classes[second])
            elif first in classes:
                found = any(second in members for members in classes[first])
            else:
                continue
            if not found:
                stale.append(f"{path.relative_to(REPO_ROOT)}: `{span}`")
    assert not stale, "names no source defines:\n" + "\n".join(stale)
