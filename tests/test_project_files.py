"""The project's own files: one version everywhere, the licence, no history words, links that resolve,
a parameter reference that matches the code, and test modules that name their kind."""
import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.unit]

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("croprow_msgs_py", "croprow_perception", "croprow_control", "croprow_sim", "croprow_bringup")
INTERFACE_PACKAGES = ("croprow_interfaces",)  # ament_cmake: a package.xml, no setup.py
TEXT_SUFFIXES = {".py", ".md", ".txt", ".toml", ".cfg", ".xml", ".yaml", ".yml", ".json", ".sh", ".tunables", ""}


def tracked_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    return [ROOT / p for p in out.decode().split("\0") if p]


def test_one_version_everywhere():
    pyproject = (ROOT / "pyproject.toml").read_text()
    version = re.search(r'^version = "([^"]+)"', pyproject, re.M).group(1)
    found = {"pyproject.toml": version}
    for pkg in PACKAGES:
        xml = (ROOT / pkg / "package.xml").read_text()
        found[f"{pkg}/package.xml"] = re.search(r"<version>([^<]+)</version>", xml).group(1)
        # each colcon setup.py calls ament_setup.setup_package, which holds the version they share
        assert "setup_package(" in (ROOT / pkg / "setup.py").read_text(), f"{pkg}/setup.py does not use ament_setup"
    for pkg in INTERFACE_PACKAGES:
        xml = (ROOT / pkg / "package.xml").read_text()
        found[f"{pkg}/package.xml"] = re.search(r"<version>([^<]+)</version>", xml).group(1)
    m = re.search(r"version\s*=\s*['\"]([^'\"]+)['\"]", (ROOT / "ament_setup.py").read_text())
    found["ament_setup.py (every setup.py)"] = m.group(1) if m else "(no version)"
    assert set(found.values()) == {version}, f"versions disagree: {found}"
    assert f"## [{version}]" in (ROOT / "CHANGELOG.md").read_text(), f"CHANGELOG.md has no section for {version}"


def test_licence_is_apache_2():
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text
    assert 'license = { text = "Apache-2.0" }' in (ROOT / "pyproject.toml").read_text()
    for pkg in PACKAGES + INTERFACE_PACKAGES:
        assert "<license>Apache-2.0</license>" in (ROOT / pkg / "package.xml").read_text(), pkg


def test_no_history_words_in_tracked_text():
    pattern = re.compile(r"session [0-9]", re.I)
    hits = []
    for f in tracked_files():
        if f.suffix not in TEXT_SUFFIXES or not f.is_file():
            continue
        try:
            text = f.read_text()
        except UnicodeDecodeError:
            continue
        hits += [f"{f.relative_to(ROOT)}:{n}" for n, line in enumerate(text.splitlines(), 1) if pattern.search(line)]
    assert not hits, f"{len(hits)} lines say 'session N', e.g. {hits[:10]}"


def markdown_pages() -> list[Path]:
    return [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "CHANGELOG.md",
            *sorted((ROOT / "docs").rglob("*.md"))]


LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def test_relative_links_resolve():
    broken = []
    for page in markdown_pages():
        if not page.is_file():
            continue
        text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # links inside code blocks are code
        for target in LINK.findall(text):
            if re.match(r"^[a-z]+:", target) or target.startswith("#"):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            if not path.exists():
                broken.append(f"{page.relative_to(ROOT)} → {target}")
    assert not broken, "links to missing files:\n" + "\n".join(broken)


def test_parameter_reference_is_current():
    from croprow_bringup import param_doc

    committed = (ROOT / "docs/user/parameters.md").read_text()
    assert committed == param_doc.render(), f"docs/user/parameters.md is stale; refresh it with: {param_doc.COMMAND}"


def test_parameter_reference_check_names_the_command(tmp_path):
    stale = tmp_path / "parameters.md"
    stale.write_text("# an old reference\n")
    run = subprocess.run([sys.executable, "-m", "croprow_bringup.param_doc", "--check", str(stale)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 1
    assert "python -m croprow_bringup.param_doc --out docs/user/parameters.md" in run.stderr


KINDS = {"unit", "graph", "sim", "slow"}


def test_every_test_module_names_its_kind():
    """Each test module declares ``pytestmark`` with unit, graph, sim or slow, so ``-m`` selects every test."""
    missing = []
    for path in sorted((ROOT / "tests").glob("test_*.py")):
        marks = set()
        for stmt in ast.parse(path.read_text()).body:
            if isinstance(stmt, ast.Assign) and any(getattr(t, "id", None) == "pytestmark" for t in stmt.targets):
                values = stmt.value.elts if isinstance(stmt.value, (ast.List, ast.Tuple)) else [stmt.value]
                marks |= {v.attr for v in values if isinstance(v, ast.Attribute)}
        if not marks & KINDS:
            missing.append(path.name)
    assert not missing, f"test modules without pytestmark = [pytest.mark.unit | graph | sim | slow]: {missing}"
