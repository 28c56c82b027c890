"""The README and docs/ point at things that exist (pages, headings, bench scripts, commands); node.md says the specs.

Documentation rots when code moves; these checks make a renamed page, a retitled
section, a deleted bench script, a renamed command or a changed parameter fail
here instead of misleading a reader.
"""

from __future__ import annotations

import contextlib
import functools
import io
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mapval_ros.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]

FENCE = re.compile(r"^```.*?^```", re.MULTILINE | re.DOTALL)
INLINE_CODE = re.compile(r"`([^`\n]+)`")
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.MULTILINE)
BENCH = re.compile(r"\bbench/[\w/]+\.py\b")
COMMAND = re.compile(r"(?<![\w-])mapval ([a-z][a-z-]*)(?: ([a-z|\\]+))?")


def _prose(text: str) -> str:
    """The text outside fenced code blocks (a link or heading inside a block is an example, not a link)."""
    return FENCE.sub("", text)


def _code(text: str) -> list[str]:
    """Fenced blocks and inline code spans: where a ``mapval`` command line is written."""
    return FENCE.findall(text) + INLINE_CODE.findall(FENCE.sub("", text))


def github_anchor(heading: str) -> str:
    """The fragment GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading).replace("`", "").lower()
    return "".join(c for c in text if c.isalnum() or c in " -_").replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for heading in HEADING.findall(_prose(page.read_text(encoding="utf-8"))):
        base = github_anchor(heading)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def _page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


def test_there_are_pages_to_check():
    assert (ROOT / "README.md").is_file()
    assert len(PAGES) >= 7, [p.name for p in PAGES]


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_relative_link_resolves(page: Path):
    broken = []
    for target in LINK.findall(_prose(page.read_text(encoding="utf-8"))):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path, _, fragment = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target}: no file {file}")
        elif fragment and file.suffix == ".md" and fragment not in anchors(file):
            broken.append(f"{target}: no heading '#{fragment}' in {file.name}")
    assert not broken, "\n".join(broken)


def test_every_docs_page_is_linked_from_the_readme():
    readme = _prose((ROOT / "README.md").read_text(encoding="utf-8"))
    linked = {(ROOT / t.partition("#")[0]).resolve() for t in LINK.findall(readme)}
    assert not [p.name for p in DOCS.glob("*.md") if p.resolve() not in linked]


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_bench_script_named_exists(page: Path):
    named = set(BENCH.findall(page.read_text(encoding="utf-8")))
    assert not sorted(n for n in named if not (ROOT / n).is_file())


@functools.cache
def _parser():
    return build_parser()


def _is_command(words: list[str]) -> bool:
    """Whether ``mapval WORDS --help`` is a command line the parser knows (exit 0, not a usage error)."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            _parser().parse_args([*words, "--help"])
        except SystemExit as exc:
            return exc.code == 0
    return False


def test_the_command_check_can_fail():
    assert _is_command(["validate"]) and _is_command(["map", "info"])
    assert not _is_command(["valdiate"]) and not _is_command(["map", "infos"])


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_mapval_command_named_exists(page: Path):
    named = set()
    for code in _code(page.read_text(encoding="utf-8")):
        for command, action in COMMAND.findall(code):
            if command == "map" and action:
                named.update(("map", a) for a in re.split(r"[|\\]+", action) if a)
            else:
                named.add((command,))
    unknown = sorted(" ".join(words) for words in named if not _is_command(list(words)))
    assert not unknown, f"{page.name} names commands mapval does not have: {unknown}"


def test_ci_runs_the_readme_test_command():
    """.ci/run runs the README's test command (same pytest options, environment, extras): CI checks what readers run."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    command = re.search(
        r"^pip install -e '\.\[([\w,]+)\]' && ((?:\w+=\S+ )*)(python -m pytest.*)$", readme, re.MULTILINE
    )
    assert command, "no test command (pip install -e '.[...]' && ... python -m pytest ...) in the README"
    extras, environment, tests = command.groups()
    assert re.search(rf"^{re.escape(tests)}$", ci, re.MULTILINE), f".ci/run does not run {tests!r}"
    for assignment in environment.split():
        assert re.search(rf"^export {re.escape(assignment)}$", ci, re.MULTILINE), (
            f".ci/run does not export {assignment}"
        )
    installed = re.search(r"^pip install -q -e '\.\[([\w,]+)\]'$", ci, re.MULTILINE)
    assert installed and set(extras.split(",")) <= set(installed.group(1).split(",")), "extras the README installs"


def test_the_node_parameter_table_is_written_from_the_specs():
    """docs/node.md's parameter table is the specs' and the shipped defaults', not a hand copy that drifts."""
    check = subprocess.run(
        [sys.executable, str(DOCS / "parameters.py"), "--check"], capture_output=True, text=True, check=False
    )
    assert check.returncode == 0, check.stdout + check.stderr
