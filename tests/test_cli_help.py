"""``--help``: every sampler's options listed by sampler, with default and range;
every option and argument of every sub-command explained; no raw markup."""

import argparse
import os
import subprocess
import sys

import pytest

from granlp.cli import build_parser
from granlp.samplers import SAMPLERS, get_sampler


def _subparsers():
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, action.choices


@pytest.fixture(scope="module")
def sample_help():
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", os.pathsep.join(p for p in sys.path if p))
    proc = subprocess.run([sys.executable, "-m", "granlp.cli", "sample", "--help"], capture_output=True, text=True,
                          timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _section(text, name):
    """The block of ``--help`` under the heading of sampler ``name``."""
    start = text.index(f"\n--sampler {name}") + 1  # a heading starts a line
    return text[start:].split("\n--sampler ", 1)[0]


@pytest.mark.parametrize("name", list(SAMPLERS))
def test_sample_help_lists_each_samplers_options(sample_help, name):
    block = _section(sample_help, name)
    cls = get_sampler(name)
    shown = [o for o in cls.OPTIONS if o.cli]
    assert shown, f"{name} declares no command-line option"
    flat = " ".join(block.split())
    for opt in shown:
        assert opt.flag in block
        line = opt.help_text()
        assert " ".join(line.split()) in flat
        if opt.kind is not bool:
            assert "default" in line
        if opt.kind in (int, float) and (opt.low is not None or opt.high is not None):
            assert any(s in line for s in (">=", "<=", "> ", "< ", " in [", " in ("))


def test_sample_help_example_lines(sample_help):
    flat = " ".join(_section(sample_help, "sequential").split())
    assert "--max-draws MAX_DRAWS budget of draws plus failures per network; integer >= 1; default: 2000 per bead" in flat
    flat = " ".join(_section(sample_help, "exact").split())
    assert "--max-redraws MAX_REDRAWS" in flat and "integer >= 0; default 50" in flat


def test_sample_help_gives_units(sample_help):
    flat = " ".join(sample_help.split())
    assert "in beads" in flat and "in degrees" in flat and "in bead weights" in flat
    assert "time limit per LP solve, in s" in flat


def test_every_option_has_help():
    parser, subs = _subparsers()
    missing = []
    for cmd, sub in subs.items():
        for action in sub._actions:
            if action.help is None and not isinstance(action, argparse._HelpAction):
                missing.append(f"{cmd} {action.option_strings or action.dest}")
        for _, _, actions in sub.sections:
            missing += [f"{cmd} {a.option_strings}" for a in actions if not a.help]
    assert not missing, missing


@pytest.mark.parametrize("cmd, flag, words", [
    ("check", "file", "network file"),
    ("show", "--dpi", "dots per inch"),
    ("compare", "--seed", "root seed"),
    ("compare", "--progress", "progress bar"),
])
def test_named_help(cmd, flag, words):
    _, subs = _subparsers()
    action = next(a for a in subs[cmd]._actions if flag in a.option_strings or a.dest == flag)
    assert words in action.help


def test_no_raw_markup_in_help():
    parser, subs = _subparsers()
    texts = [parser.format_help()] + [s.format_help() for s in subs.values()] + [s.description or "" for s in subs.values()]
    for t in texts:
        assert "``" not in t and ":mod:" not in t and ":func:" not in t


def test_python_m_granlp_is_the_command_line():
    # ``python -m granlp`` is the ``granlp`` entry point: same sub-commands, same exit codes
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", os.pathsep.join(p for p in sys.path if p))
    ok = subprocess.run([sys.executable, "-m", "granlp", "--help"], capture_output=True, text=True, timeout=600, env=env)
    assert ok.returncode == 0, ok.stderr
    for command in ("sample", "check", "compare", "ensemble"):
        assert command in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "granlp", "check", "/nonexistent/x.npz"], capture_output=True,
                         text=True, timeout=600, env=env)
    said = bad.stdout + bad.stderr
    assert bad.returncode == 1 and "Traceback" not in said and "no such file" in said
