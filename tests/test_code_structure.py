"""The package's shape stays readable: short functions, compiled kernels with few
parameters, no planning vocabulary in the product.

These are limits the code base keeps on purpose (a long function or a kernel with
dozens of positional arrays is where a reader gets lost); a change that needs more
should split the function or pass a record (e.g. :class:`granlp._kernels.Lattice`).
"""

import ast
import pathlib
import re
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "granlp"
MAX_LINES = 120
MAX_KERNEL_PARAMS = 12


def _functions():
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield path.relative_to(ROOT), node


def _compiled(node):
    return any(re.search(r"\b(n?jit|generated_jit)\b", ast.unparse(d)) for d in node.decorator_list)


def test_no_function_is_longer_than_the_limit():
    long = [f"{p}:{n.lineno} {n.name} ({n.end_lineno - n.lineno + 1} lines)"
            for p, n in _functions() if n.end_lineno - n.lineno + 1 > MAX_LINES]
    assert not long, long


def test_compiled_kernels_take_few_parameters():
    kernels = [(p, n) for p, n in _functions() if _compiled(n)]
    assert len(kernels) > 20  # the scan does see the numba kernels
    wide = [f"{p}:{n.lineno} {n.name} ({len(n.args.args) + len(n.args.kwonlyargs)} parameters)"
            for p, n in kernels if len(n.args.args) + len(n.args.kwonlyargs) > MAX_KERNEL_PARAMS]
    assert not wide, wide


def test_the_repository_speaks_of_granlp_only():
    """No tracker or planning words (the word issue or session followed by a number) in tracked files."""
    try:
        files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    pattern = re.compile(r"issue [0-9]|session [0-9]", re.IGNORECASE)
    hits = []
    for name in files:
        path = ROOT / name
        if path.suffix in (".png", ".npz", ".npy", ".pdf", ".gz") or not path.is_file():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        hits += [f"{name}:{k + 1}" for k, line in enumerate(text.splitlines()) if pattern.search(line)]
    assert not hits, hits
