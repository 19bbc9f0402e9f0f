"""Measured figures as files the docs link to: ``--results`` makes an eval tool write what
it prints with ``--json`` into ``docs/results/<name>.json``, stamped with the commit (and
whether the tree had changes), the date and the command, so a figure in the docs says
where and when it was measured and is replaced, not edited, when measured again."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"


def _commit() -> str:
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=True, timeout=10).stdout.strip()
    try:
        commit = git("rev-parse", "--short", "HEAD")
        return commit + ("+changes" if git("status", "--porcelain", "--", "cells", "graphkit",
                                           "graphs", "tools") else "")
    except (OSError, subprocess.SubprocessError):
        return ""


def save_results(name: str, payload: dict[str, Any], argv: list[str] | None = None) -> Path:
    """Write ``docs/results/<name>.json``: the tool's JSON result with its stamp."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    args = sys.argv[1:] if argv is None else argv
    record = {"tool": name, "command": " ".join(["python", f"tools/{Path(sys.argv[0]).name}",
                                                  *args]),
              "commit": _commit(), "date": time.strftime("%Y-%m-%d"), "results": payload}
    path = RESULTS / f"{name}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(path)
    print(f"wrote {path.relative_to(ROOT)}", file=sys.stderr)
    return path
