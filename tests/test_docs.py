"""Run the examples in README.md and docs/*.md, so the docs cannot drift from the code.

In each Markdown file, in order, in a temporary folder laid out like a checkout (``graphs/``,
``tools/`` and ``tests/`` linked in, so ``tests/data/`` holds the real files):

* ```` ```yaml file=NAME ```` blocks are written to NAME;
* ```` ```python ```` blocks are executed (one namespace per file);
* ```` ```console ```` blocks hold ``$ graphkit ...`` (or ``$ python tools/...``) commands,
  each followed by its
  expected output (stdout and stderr together): lines must match in order, ``...`` on a
  line of its own stands for any number of lines (inside a line, for any text), and
  ``[exit N]`` gives the exit code
  (default 0).

Blocks of other languages (``sh`` set-up commands) are not run here.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import runpy
import shlex
import sys
from pathlib import Path

import pytest

from graphkit.cli import main
from tests.conftest import REPO

DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```\s*$", re.DOTALL | re.MULTILINE)


def blocks(path: Path) -> list[tuple[str, str, str, int]]:
    text = path.read_text()
    out = []
    for m in FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        out.append((m.group(1), m.group(2).strip(), m.group(3), line))
    return out


def line_matches(expected: str, actual: str) -> bool:
    """Equal after trimming; '...' inside a line matches any text."""
    expected, actual = expected.rstrip(), actual.rstrip()
    if "..." not in expected:
        return expected == actual
    pattern = ".*".join(re.escape(part) for part in expected.split("..."))
    return re.fullmatch(pattern, actual) is not None


def lines_match(expected: list[str], actual: list[str]) -> bool:
    """Match with '...' as a wildcard for any number of lines."""
    memo: dict[tuple[int, int], bool] = {}

    def go(i: int, j: int) -> bool:
        key = (i, j)
        if key in memo:
            return memo[key]
        if i == len(expected):
            ok = j == len(actual)
        elif expected[i] == "...":
            ok = any(go(i + 1, k) for k in range(j, len(actual) + 1))
        else:
            ok = j < len(actual) and line_matches(expected[i], actual[j]) and go(i + 1, j + 1)
        memo[key] = ok
        return ok
    return go(0, 0)


def run_tool(argv: list[str]) -> tuple[int, str]:
    """Exit code and output (stdout and stderr) of ``python TOOL ARGS...``, run in this
    process (no new interpreter to start and no numba kernels to load again)."""
    buffer = io.StringIO()
    saved, saved_path = sys.argv, list(sys.path)
    sys.argv = list(argv)
    sys.path.insert(0, str(Path(argv[0]).resolve().parent))  # as python puts it first
    code = 0
    try:
        with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
            runpy.run_path(argv[0], run_name="__main__")
    except SystemExit as stop:
        if isinstance(stop.code, str):
            buffer.write(stop.code + "\n")
            code = 1
        else:
            code = stop.code or 0
    finally:
        sys.argv, sys.path[:] = saved, saved_path
    return code, buffer.getvalue()


def run_console(block: str, where: str) -> None:
    commands: list[tuple[str, list[str]]] = []
    for line in block.splitlines():
        if line.startswith("$ "):
            commands.append((line[2:], []))
        elif commands:
            commands[-1][1].append(line)
    for command, expected in commands:
        argv = shlex.split(command)
        assert argv[0] in ("graphkit", "python"), f"{where}: cannot run `{command}` here"
        code_expected = 0
        if expected and re.fullmatch(r"\[exit \d+\]", expected[-1].strip()):
            code_expected = int(expected.pop().strip()[6:-1])
        expected = [e for e in expected if e.strip()]
        if argv[0] == "python":  # a tool: run its file as __main__, as the user would
            code, output = run_tool(argv[1:])
        else:
            buffer = io.StringIO()
            with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
                code = main(argv[1:])
            output = buffer.getvalue()
        actual = [a for a in output.splitlines() if a.strip()]
        assert code == code_expected, f"{where}: `{command}` exited {code}:\n{output}"
        assert lines_match(expected, actual), (
            f"{where}: `{command}` printed:\n{output}\nexpected:\n" + "\n".join(expected))


@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_doc_examples_run(doc: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    project = tmp_path / "project"  # laid out like a checkout
    project.mkdir()
    for name in ("graphs", "tools", "tests"):
        os.symlink(REPO / name, project / name)
    monkeypatch.chdir(project)
    tmp_path = project
    namespace: dict[str, object] = {"__name__": f"doc_{doc.stem}"}
    ran = 0
    for lang, info, body, line in blocks(doc):
        where = f"{doc.name}:{line}"
        attrs = dict(a.split("=", 1) for a in info.split() if "=" in a)
        if lang == "yaml" and "file" in attrs:
            (tmp_path / attrs["file"]).write_text(body)
        elif lang == "python":
            exec(compile(body, where, "exec"), namespace)  # noqa: S102 - our own docs
            ran += 1
        elif lang == "console":
            run_console(body, where)
            ran += 1
    assert ran or doc.name == "architecture.md", f"{doc.name} has no runnable example"


def test_line_matcher_wildcards() -> None:
    assert lines_match(["a", "...", "c"], ["a", "b", "b", "c"])
    assert not lines_match(["a", "c"], ["a", "b", "c"])
    assert lines_match(["...", "c"], ["a", "c"])
    assert not lines_match(["a"], ["a", "b"])
    assert lines_match(["took ... s"], ["took 2.5 s"])
