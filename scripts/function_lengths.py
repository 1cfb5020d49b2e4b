"""List the longest function bodies in litebot/ (docstring aside), longest first.

A body's length is ``end_lineno`` minus the line of its first statement after the docstring
(issue 14's count; the limit is 70). Usage: ``python scripts/function_lengths.py [N] [--over LINES]``.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "litebot"


def body_lengths(root: Path = PACKAGE):
    """``[(lines, "path:line name"), ...]`` for every function and method under ``root``."""
    out = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str) and len(body) > 1):
                body = body[1:]
            lines = node.end_lineno - body[0].lineno  # as issue 14 counts (its last line aside)
            out.append((lines, f"{path.relative_to(root.parent)}:{node.lineno} {node.name}"))
    return sorted(out, reverse=True)


def main(argv) -> int:
    over = None
    if "--over" in argv:
        i = argv.index("--over")
        over = int(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    n = int(argv[0]) if argv else 10
    rows = body_lengths()
    rows = [r for r in rows if r[0] > over] if over is not None else rows[:n]
    for lines, where in rows:
        print(f"{lines:4d}  {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
