"""The command line sits on top: no domain module imports it, and no sampler carries
argparse code (their options are declarations, :class:`granlp.options.Option`)."""

import ast
import pathlib

import pytest

import granlp
from granlp.options import Option
from granlp.samplers import SAMPLERS, get_sampler

ROOT = pathlib.Path(granlp.__file__).parent


def _imports(path):
    """Every module name an import statement of ``path`` names (relative ones with dots)."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = "." * node.level + (node.module or "")
            yield base
            for a in node.names:
                yield base + ("" if base.endswith(".") else ".") + a.name


def _resolve(path, name):
    """The absolute module name of an import written in ``path``."""
    if not name.startswith("."):
        return name
    level = len(name) - len(name.lstrip("."))
    pkg = list(path.relative_to(ROOT.parent).parts[:-1])
    base = pkg[: len(pkg) - (level - 1)]
    rest = name.lstrip(".")
    return ".".join(base + ([rest] if rest else []))


# granlp/__main__.py is the command line's own entry point (``python -m granlp``)
DOMAIN = [p for p in ROOT.rglob("*.py")
          if "cli" not in p.relative_to(ROOT).parts and p.relative_to(ROOT) != pathlib.Path("__main__.py")]


@pytest.mark.parametrize("path", DOMAIN, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_domain_module_imports_the_command_line(path):
    for name in _imports(path):
        full = _resolve(path, name)
        assert not (full == "granlp.cli" or full.startswith("granlp.cli.")), f"{path} imports {full}"
        assert full != "argparse" or path.name == "__main__.py", f"{path} imports argparse"


@pytest.mark.parametrize("name", list(SAMPLERS))
def test_samplers_declare_their_options(name):
    cls = get_sampler(name)
    assert cls.OPTIONS and all(isinstance(o, Option) for o in cls.OPTIONS)
    assert not hasattr(cls, "add_arguments") and not hasattr(cls, "from_args")
    flags = [o.flag for o in cls.OPTIONS if o.cli]
    assert len(flags) == len(set(flags))
    for o in cls.OPTIONS:
        assert o.help, o.name
        # the declared default passes the declaration
        assert o.check(o.default) == o.default
