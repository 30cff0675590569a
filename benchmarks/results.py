"""What a benchmark prints is also kept: ``benchmarks/results/<name>.json``.

Every script under ``benchmarks/`` runs its ``main()`` inside ``recorded(name)``; what
it prints goes to the terminal as before and, when it finishes, into one JSON file:

    {"benchmark": name, "argv": [...], "finished": ISO time (UTC), "seconds": wall time,
     "commit": "abc1234" (+ "-dirty" with uncommitted changes), "machine": "...",
     "tables": [{"title": the line before the table or null, "columns": [...],
                 "rows": [[cell, ...], ...]}, ...],   # numbers as numbers, bold removed
     "stdout": everything printed}

so the figures a document quotes can be read back by a program, with the commit and the
machine they came from.  ``VIBRACK_RESULTS_DIR`` moves the folder (tests use it).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import platform
import re
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent


def results_dir() -> Path:
    return Path(os.environ.get("VIBRACK_RESULTS_DIR") or HERE / "results")


def _cell(text: str):
    text = text.strip().replace("**", "")
    try:
        return float(text)
    except ValueError:
        return text


def parse_tables(text: str) -> list[dict]:
    """The markdown tables in ``text``: header row, a ``|---|`` row, then rows."""
    lines = text.splitlines()
    tables, i = [], 0
    while i < len(lines) - 1:
        head, rule = lines[i].strip(), lines[i + 1].strip()
        if head.startswith("|") and re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", rule):
            title = next((ln.strip() for ln in reversed(lines[:i]) if ln.strip()), None)
            columns = [c.strip() for c in head.strip("|").split("|")]
            rows, i = [], i + 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append([_cell(c) for c in lines[i].strip().strip("|").split("|")])
                i += 1
            tables.append({"title": title, "columns": columns, "rows": rows})
        else:
            i += 1
    return tables


def _commit() -> str | None:
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=HERE,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:
        return None
    return (sha + ("-dirty" if dirty else "")) or None


class _Tee(io.TextIOBase):
    def __init__(self, *streams):
        self.streams = streams

    def write(self, s):
        for stream in self.streams:
            stream.write(s)
        return len(s)

    def flush(self):
        for stream in self.streams:
            stream.flush()


@contextlib.contextmanager
def recorded(name: str):
    """Run the block with its stdout kept; write ``results/<name>.json`` if it succeeds
    (a failed run leaves the last good record in place)."""
    kept = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(_Tee(sys.stdout, kept)):
        yield
    text = kept.getvalue()
    record = {
        "benchmark": name,
        "argv": sys.argv[1:],
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
        "seconds": round(time.perf_counter() - t0, 1),
        "commit": _commit(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor()}",
        "tables": parse_tables(text),
        "stdout": text,
    }
    out = results_dir()
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps(record, indent=1) + "\n")
    print(f"(kept in {path})", file=sys.stderr)
