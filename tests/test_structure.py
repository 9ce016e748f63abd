"""The house rules, checked: the import table of docs/ARCHITECTURE.md for every module of the package
(function-local and TYPE_CHECKING imports included), no cycles between floors, the CLI's imports, module sizes,
the math core free of file I/O and plotting at import, and packaging of every package folder."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: The root's leaf modules: every floor may use them (they import nothing of mocap_id but each other).
LEAVES = {"errors", "_validate", "_version", "_plain", "_lists"}
MAX_LINES = 900


def import_table() -> dict[str, set[str]]:
    """Floor -> floors it may import, read from the one place that states it (docs/ARCHITECTURE.md)."""
    text = (REPO / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- import-table:start -->(.*?)<!-- import-table:end -->", text, re.S)
    assert block, "docs/ARCHITECTURE.md has no import-table block"
    table = {}
    for line in block.group(1).splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 2 or not cells[0].startswith("`"):
            continue
        table[cells[0].strip("`")] = set(re.findall(r"`([a-z_]+)`", cells[1]))
    return table


def _module_files() -> dict[str, Path]:
    """Installed module name -> source file, for mocap_id/, cli/ (mocap_id.cli) and data/sample/."""
    out = {}
    for base, prefix in ((REPO / "mocap_id", ("mocap_id",)), (REPO / "cli", ("mocap_id", "cli")),
                         (REPO / "data" / "sample", ("mocap_id", "sample"))):
        for p in base.rglob("*.py"):
            parts = list(prefix) + list(p.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path) -> set[str]:
    """Every mocap_id module ``name`` imports, anywhere in the file."""
    is_pkg = path.name == "__init__.py"
    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "mocap_id"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "mocap_id":
                continue
            if target == "mocap_id":  # `from mocap_id import X`: X is a module or a name of the root facade
                found |= {f"mocap_id.{a.name}" for a in node.names}
            else:
                found.add(target)
    return found


def _floor(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "<root>"


MODULES = _module_files()


def test_the_table_names_every_floor_and_is_acyclic():
    table = import_table()
    floors = {_floor(m) for m in MODULES} - {"<root>"} - LEAVES
    assert floors == set(table), f"floors without a row: {sorted(floors - set(table))}; rows without a floor: " \
                                 f"{sorted(set(table) - floors)}"
    seen: dict[str, int] = {}

    def visit(f: str, path: tuple[str, ...]) -> None:  # depth-first: a grey node met again is a cycle
        assert seen.get(f) != 1, f"import table has a cycle: {' -> '.join(path + (f,))}"
        if seen.get(f) == 2:
            return
        seen[f] = 1
        for g in table[f]:
            visit(g, path + (f,))
        seen[f] = 2

    for f in table:
        visit(f, ())


def test_every_module_keeps_to_the_import_table():
    table = import_table()
    bad = []
    for name, path in sorted(MODULES.items()):
        floor = _floor(name)
        for target in sorted(_imports(name, path)):
            tf = _floor(target)
            if name == "mocap_id" or tf == floor:
                continue
            if floor in LEAVES:
                ok = tf in LEAVES
            elif tf == "<root>":
                ok = False  # from mocap_id import <a name of the facade>: steps around the table
            else:
                ok = tf in LEAVES or tf in table[floor]
            if not ok:
                bad.append(f"{name} imports {target}")
    assert not bad, "imports against docs/ARCHITECTURE.md's table:\n" + "\n".join(bad)


def test_no_import_cycles_between_top_level_modules():
    """Module-level cycles among the root's own modules and floors (a floor counts as one node)."""
    graph: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        graph.setdefault(_floor(name), set()).update(
            _floor(t) for t in _imports(name, path) if _floor(t) != _floor(name) and name != "mocap_id")
    state: dict[str, int] = {}

    def visit(n: str, path: tuple[str, ...]) -> None:
        assert state.get(n) != 1, f"import cycle: {' -> '.join(path + (n,))}"
        if state.get(n) == 2:
            return
        state[n] = 1
        for m in graph.get(n, ()):
            visit(m, path + (n,))
        state[n] = 2

    for n in list(graph):
        visit(n, ())


def test_cli_imports_only_the_use_cases():
    for name, path in MODULES.items():
        if _floor(name) == "cli":
            others = {t for t in _imports(name, path) if _floor(t) not in ("cli", "app", "errors", "_version")}
            assert not others, f"{name} imports {sorted(others)}; the CLI calls mocap_id.app only"


def test_no_hand_written_module_is_over_900_lines():
    long = []
    for p in [*REPO.glob("mocap_id/**/*.py"), *REPO.glob("cli/**/*.py")]:
        lines = p.read_text(encoding="utf-8").splitlines()
        if lines and "generated" in lines[0].lower():
            continue
        if len(lines) > MAX_LINES:
            long.append(f"{p.relative_to(REPO)}: {len(lines)} lines")
    assert not long, f"over {MAX_LINES} lines (one topic per module: split it): {long}"


@pytest.mark.parametrize("source, target", [
    ("def f():\n    from mocap_id.report import render_reports\n", "mocap_id.report"),
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from mocap_id.app.result import AnalysisResult\n",
     "mocap_id.app.result"),
    ("def f():\n    from ..report import figures\n", "mocap_id.report"),
    ("from mocap_id import load_models\n", "mocap_id.load_models")])
def test_the_import_check_sees_local_relative_and_type_checking_imports(tmp_path, source, target):
    """The checker itself: what it must not miss in a module of the io floor."""
    p = tmp_path / "mod.py"
    p.write_text(source)
    assert target in _imports("mocap_id.io.mod", p)


CORE = ("mocap_id.model", "mocap_id.kinematics", "mocap_id.dynamics", "mocap_id.control", "mocap_id.simulate",
        "mocap_id.gaitopt", "mocap_id.anthropometry")
# The core reads no files at import: no C3D, TOML or URDF readers, no CLI, plotting or reports.
FORBIDDEN = ("ezc3d", "typer", "matplotlib", "mocap_id.io", "mocap_id.cli", "mocap_id.report", "jinja2", "tomllib",
             "tomli_w", "mocap_id.app")


def test_math_core_imports_no_io_cli_or_plotting():
    mods = sorted(m for m in MODULES if m.startswith(CORE))
    code = ("import sys, importlib\n"
            f"for m in {mods!r}:\n    importlib.import_module(m)\n"
            f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
            "print('BAD=' + ','.join(bad))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "BAD=", r.stdout


def test_every_package_directory_is_listed_in_pyproject():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    listed = set(cfg["packages"])
    mapped = {v: k for k, v in cfg["package-dir"].items()}
    found = set()
    for init in REPO.glob("mocap_id/**/__init__.py"):
        rel = init.parent.relative_to(REPO)
        found.add(".".join(rel.parts))
    found |= {mapped["cli"], mapped["data/sample"]}
    assert found <= listed, f"not listed in pyproject packages: {sorted(found - listed)}"


def test_installed_package_exposes_cli_and_sample_under_mocap_id():
    code = "import mocap_id.cli.app, mocap_id.sample; import importlib.util as u; print(u.find_spec('cli'))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/", timeout=60)
    assert r.returncode == 0, r.stderr
    # nothing installs a top-level module named `cli`
    assert r.stdout.strip() == "None"


#: Citations of documents the repository does not contain (the project's planning notes lived beside it).
_OUTSIDE = re.compile(r"\bSPEC\b(?! ?=)|SPEC\.md|separable-control-math|\bSTYLE\b(?:\.md| habit|:)|"
                      r"reference/[\w-]+\.(?:md|tex)|\.\./shared/(?!data\b)")


def test_no_file_cites_a_document_the_repository_does_not_contain():
    """Code, docs, reports and data notes cite the paper and docs/ only. Reading test data from ../shared/data
    is data, not a citation, and stays allowed."""
    try:
        listed = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, timeout=60,
                                check=True).stdout.split()
        files = [REPO / f for f in listed]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: every file under the root
        files = [p for p in REPO.rglob("*") if p.is_file() and ".git" not in p.parts]
    bad = []
    for p in files:
        if p.resolve() == Path(__file__).resolve():  # this checker's own patterns and examples
            continue
        if p.suffix not in (".py", ".md", ".toml", ".txt", ".cff", ".cfg", ".html", ".csv", "") or not p.is_file():
            continue
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if _OUTSIDE.search(line):
                bad.append(f"{p.relative_to(REPO)}:{n}: {line.strip()[:100]}")
    assert not bad, "citations of documents outside the repository:\n" + "\n".join(bad)


def test_the_citation_check_catches_what_it_is_for():
    for line in ("see SPEC §6", "(SPEC §§8, 9)", "separable-control-math §5", "STYLE habit 9", "reference/paper.tex",
                 "../shared/SPEC.md"):
        assert _OUTSIDE.search(line), line
    for line in ('SHARED = REPO.parent / "shared" / "data"', "../shared/data/leg2d", "CSV_SPEC = 1", "SPECIAL"):
        assert not _OUTSIDE.search(line), line


@pytest.mark.parametrize("package", ["mocap_id", "mocap_id.kinematics"])
def test_every_lazily_exported_name_resolves(package):
    """The lazy facades name their modules in strings: a module moved without updating them would break
    ``mocap_id.analyze_file`` (say) only when a user first touches it. Checked in a fresh interpreter."""
    code = (f"import importlib\nm = importlib.import_module({package!r})\n"
            "bad = [n for n in m.__all__ if not hasattr(m, n)]\nprint('BAD=' + ','.join(bad))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "BAD=", r.stdout
