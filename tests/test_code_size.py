"""Size limits of issue 11: no function in ``torchglare/`` longer than 80 lines of code, ``cli.py`` at most
300 lines. A function's code lines are its non-blank lines that are not comments, from the first
statement after its docstring to its end (nested functions count in their parent too)."""

from __future__ import annotations

import ast
from pathlib import Path

import torchglare

PACKAGE = Path(torchglare.__file__).parent
MAX_FUNCTION_LINES = 80
MAX_CLI_LINES = 300


def code_lines(source: str, node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    body = node.body
    first = body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        if len(body) == 1:
            return 0
        first = body[1]
    start = min([first.lineno] + [d.lineno for d in getattr(first, "decorator_list", [])])
    lines = source.splitlines()[start - 1 : node.end_lineno]
    return sum(1 for line in lines if line.strip() and not line.strip().startswith("#"))


def function_sizes(source: str) -> list[tuple[str, int, int]]:
    """``(name, line, code lines)`` of every function and method in ``source``."""
    return [(n.name, n.lineno, code_lines(source, n)) for n in ast.walk(ast.parse(source))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]


def test_no_function_is_longer_than_80_code_lines():
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for name, line, size in function_sizes(path.read_text(encoding="utf-8")):
            if size > MAX_FUNCTION_LINES:
                long.append(f"{path.relative_to(PACKAGE.parent)}:{line} {name}: {size} code lines")
    assert long == []


def test_cli_is_at_most_300_lines():
    assert len((PACKAGE / "cli.py").read_text(encoding="utf-8").splitlines()) <= MAX_CLI_LINES


def test_the_count_skips_the_docstring_comments_and_blank_lines_only():
    body = "\n".join(f"    x{i} = {i}" for i in range(81))
    source = f'def f():\n    """Doc.\n\n    More doc.\n    """\n    # a comment\n\n{body}\n    return x0\n'
    assert function_sizes(source) == [("f", 1, 82)]
    nested = "def g(a):\n    def h():\n        return 1\n\n    return h() + a\n"
    assert dict((n, s) for n, _, s in function_sizes(nested)) == {"g": 3, "h": 1}
    assert function_sizes('def k():\n    """Only a docstring."""\n') == [("k", 1, 0)]
