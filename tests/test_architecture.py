"""docs/architecture.md's module map names every module of the package, and only those."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_module_map_matches_the_package():
    package = ROOT / "src" / "gfpas"
    modules = {
        str(path.relative_to(package))
        for path in package.rglob("*.py")
        if path.name != "__init__.py" or path.parent == package
    } - {"__init__.py"}
    page = (ROOT / "docs" / "architecture.md").read_text()
    mapped = set(re.findall(r"^\| `([\w/]+\.py)` \|", page, flags=re.MULTILINE))
    assert sorted(modules - mapped) == [], "modules missing from docs/architecture.md"
    assert sorted(mapped - modules) == [], "docs/architecture.md names modules that are gone"


def _gfpas_imports(path: Path) -> set[str]:
    """The modules `path` imports (at any depth of its code, type-checking blocks included)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def _importing(layers: tuple[str, ...], forbidden: tuple[str, ...]) -> dict[str, list[str]]:
    """Per module of `layers` (packages under src/gfpas), the `forbidden` modules it imports."""
    package = ROOT / "src" / "gfpas"
    found = {}
    for layer in layers:
        for path in (package / layer).rglob("*.py"):
            names = sorted(name for name in _gfpas_imports(path) if name.startswith(forbidden))
            if names:
                found[str(path.relative_to(package))] = names
    return found


def test_only_tasks_and_report_talk_to_tracking():
    # The layers below the tasks hand records to their caller and log nothing themselves.
    below = ("es", "search", "adapt", "models", "driving")
    assert _importing(below, ("gfpas.tracking", "mlflow")) == {}


def test_tracking_imports_none_of_the_engine_or_the_loops():
    assert _importing(("tracking",), ("gfpas.es", "gfpas.search", "gfpas.adapt")) == {}


def test_every_metric_name_in_the_tasks_and_the_report_is_registered():
    # log_metrics refuses a name METRICS lacks, so a task cannot log an unregistered metric;
    # this holds the report (which only reads) and the tasks to the same table. Prefixes
    # ("adapt/total_") and artifact paths ("search/trainings.json") are not names; a name of
    # several segments ("evaluate/by_road/rural/episodes") may instance a <placeholder> entry.
    from gfpas.tracking.metrics import STEP_AXES, registered

    package = ROOT / "src" / "gfpas"
    named, unknown = 0, []
    for layer in ("tasks", "report"):
        for path in (package / layer).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if not (isinstance(node, ast.Constant) and isinstance(node.value, str)):
                    continue
                name = node.value
                if re.fullmatch(r"[a-z_]+(/[a-z0-9_]*[a-z0-9])+", name) and (
                    name.split("/")[0] in STEP_AXES
                ):
                    named += 1
                    if not registered(name):
                        unknown.append(f"{path.relative_to(package)}: {name}")
    assert named > 50 and unknown == []
