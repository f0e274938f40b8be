"""The README is a short front door whose concept table points at code that exists.

* every backticked dotted path in the "paper concept -> function" table resolves:
  the longest importable module prefix is imported and the rest is looked up with
  getattr; the object is a class or callable;
* the README has at most 220 lines, and every docs/*.md it links to exists (so do
  the relative links inside docs/*.md, anchors included);
* no tracked text file names a path outside the repository (this checkout's own parent
  folder, or a folder beside it, other than the public MovingAI data the benchmark scripts
  read by default), and the user's documents (README, docs) name no folder beside it at all.
"""
from __future__ import annotations

import importlib
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
MAX_LINES = 220
DOTTED = re.compile(r"`(lhd(?:\.[A-Za-z_]\w*)+)`")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def concept_table(text: str) -> list[list[str]]:
    """Rows (cells) of the table whose header starts with 'paper concept'."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        cells = [c.strip().lower() for c in line.strip().strip("|").split("|")]
        if line.lstrip().startswith("|") and cells and cells[0] == "paper concept":
            rows = []
            for row in lines[i + 2:]:                      # skip the header and the |---| line
                if not row.lstrip().startswith("|"):
                    break
                rows.append([c.strip() for c in row.strip().strip("|").split("|")])
            return rows
    return []


def concept_paths() -> list[str]:
    out = []
    for row in concept_table(README.read_text()):
        out += DOTTED.findall(row[-1])
    return out


def resolve(dotted: str):
    """Import the longest importable prefix of dotted, getattr the rest."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        prefix = ".".join(parts[:k])
        try:
            obj = importlib.import_module(prefix)
        except ModuleNotFoundError as e:
            if e.name is None or not (prefix == e.name or prefix.startswith(e.name + ".")):
                raise                                   # the module exists but one of its imports is missing
            continue
        for name in parts[k:]:
            obj = getattr(obj, name)
        return obj
    raise ImportError(f"no importable prefix of {dotted}")


def test_concept_table_is_there():
    rows = concept_table(README.read_text())
    assert rows, "README has no table with a 'paper concept' header"
    for row in rows:
        assert len(row) == 3, f"row should have 3 cells (concept | equation/section | function): {row}"
        assert DOTTED.search(row[-1]), f"row names no function as a dotted path in backticks: {row}"


@pytest.mark.parametrize("dotted", concept_paths())
def test_concept_function_exists(dotted):
    try:
        obj = resolve(dotted)
    except (ImportError, AttributeError) as e:
        pytest.fail(f"README concept table: {dotted} does not resolve ({type(e).__name__}: {e})")
    assert isinstance(obj, type) or callable(obj), f"{dotted} is neither a class nor callable"


def test_readme_is_short():
    n = len(README.read_text().splitlines())
    assert n <= MAX_LINES, f"README has {n} lines, at most {MAX_LINES}"


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def _anchors(md: Path) -> set[str]:
    return {_slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.*)$", md.read_text(), re.M)}


def _relative_links(md: Path) -> list[str]:
    return [t for t in LINK.findall(md.read_text()) if not re.match(r"[a-z]+:", t)]


def _check_link(md: Path, target: str) -> str | None:
    path, _, anchor = target.partition("#")
    dest = (md.parent / path).resolve() if path else md
    if not dest.exists():
        return f"{md.relative_to(ROOT)} links to {target}: {path} does not exist"
    if anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
        return f"{md.relative_to(ROOT)} links to {target}: no heading with anchor #{anchor}"
    return None


def test_readme_links_to_docs_exist():
    docs = [t for t in _relative_links(README) if t.startswith("docs/") and t.partition("#")[0].endswith(".md")]
    assert docs, "README links to no docs/*.md"
    bad = [m for t in docs if (m := _check_link(README, t))]
    assert not bad, "\n".join(bad)


def test_links_inside_docs_exist():
    bad = [m for md in sorted((ROOT / "docs").rglob("*.md")) for t in _relative_links(md)
           if (m := _check_link(md, t))]
    assert not bad, "\n".join(bad)


BESIDE = re.escape("../" + "shared/")                              # a folder beside the checkout
OUTSIDE = re.compile(re.escape(str(ROOT.parent)) + "/|" + BESIDE + "(?!data/movingai)")


def _tracked_text_files() -> list[Path]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "-z", "--", "*.md", "*.py", "*.json", "*.toml"],
                         cwd=ROOT, capture_output=True, check=True, timeout=60).stdout.decode()
    me = Path(__file__).resolve()
    return [ROOT / p for p in out.split("\0") if p and (ROOT / p).resolve() != me and (ROOT / p).is_file()]


def test_no_tracked_file_names_a_path_outside_the_repo():
    hits = []
    for path in _tracked_text_files():
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if OUTSIDE.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()[:120]}")
    assert not hits, "paths outside the repository (only the benchmarks' MovingAI default is allowed):\n" + \
        "\n".join(hits)


def test_user_documents_name_no_folder_beside_the_checkout():
    docs = [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in docs for i, line in enumerate(p.read_text().splitlines(), 1)
            if re.search(BESIDE, line)]
    assert not hits, "a user's clone has no folder beside it: " + ", ".join(hits)
