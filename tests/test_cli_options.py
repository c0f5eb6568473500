"""Options on the command line: every refusal is one line naming the option.

Each case runs ``granlp.cli.main`` in this process (fast), and ``python -m
granlp.cli`` in a subprocess: a representative case of every sub-command in the
default run, every case with ``-m slow``.  Checked: exit code 2, one line
``granlp: error: ...`` on stderr that names the option, no Traceback.
"""

from concurrent.futures import ThreadPoolExecutor
import os
import subprocess
import sys

import numpy as np
import pytest

import granlp as gl

SLAB = ["--width", "15", "--depth", "50", "--mu", "0.4"]
SMALL = ["--width", "4", "--depth", "5", "--mu", "0.3"]

#: id -> (argv with {ok} for a valid network file and {tmp} for a fresh folder, text the error line must hold)
REFUSED = {
    "check-rtol-nan": (["check", "{ok}", "--rtol", "nan"], "--rtol"),
    "check-rtol-inf": (["check", "{ok}", "--rtol", "inf"], "--rtol"),
    "check-rtol-negative": (["check", "{ok}", "--rtol", "-1"], "--rtol"),
    "charge-layer-out-of-range": (["feasible", *SLAB, "--require-charge", "60", "0", "1"], "--require-charge Z"),
    "charge-column-out-of-range": (["feasible", *SLAB, "--require-charge", "5", "99", "1"], "--require-charge I"),
    "charge-negative-layer": (["feasible", *SLAB, "--require-charge", "-1", "7", "300"], "--require-charge Z"),
    "charge-infinite": (["feasible", *SLAB, "--require-charge", "5", "3", "inf"], "finite"),
    "charge-not-a-bead-of-the-heap": (["feasible", "--geometry", "heap", "--base", "31", "--mu", "0.2",
                                       "--require-charge", "0", "0", "1"], "no bead at layer 0"),
    "max-charge-text": (["feasible", *SLAB, "--max-charge", "a", "b", "c"], "--max-charge"),
    "compare-scale-inf": (["compare", "--samplers", "qmodel", "--scale", "inf", "--out", "{tmp}/r"], "--scale"),
    "show-dpi-huge": (["show", "{ok}", "--out", "{tmp}/m.png", "--dpi", "100000"], "--dpi"),
    "show-index-negative": (["show", "{ok}", "--out", "{tmp}/m.png", "--index", "-1"], "--index"),
    "show-index-past-end": (["show", "{ok}", "--out", "{tmp}/m.png", "--index", "7"], "--index"),
    "slab-too-wide": (["sample", "--width", "1000000000", "--mu", "0.4", "--out", "{tmp}/x.npz"], "--width"),
    "heap-too-wide": (["sample", "--geometry", "heap", "--base", "1000000000", "--mu", "0.4",
                       "--out", "{tmp}/x.npz"], "--base"),
    "fix-layers-negative": (["feasible", *SLAB, "--fix-layers", "-1"], "--fix-layers"),
    "fix-layers-past-depth": (["feasible", *SMALL, "--fix-layers", "9", "--fix-from", "{ok}"], "--fix-layers"),
    "time-limit-nan": (["feasible", *SMALL, "--time-limit", "nan"], "--time-limit"),
    "time-limit-negative": (["sample", "--sampler", "lp-vertex", *SMALL, "--time-limit", "-1",
                             "--out", "{tmp}/x.npz"], "--time-limit"),
    "workers-negative": (["ensemble", *SMALL, "--count", "4", "--workers", "-1", "--out", "{tmp}/e"], "--workers"),
    "checkpoint-every-nan": (["ensemble", *SMALL, "--count", "4", "--checkpoint-every", "nan",
                              "--out", "{tmp}/e"], "--checkpoint-every"),
    "checkpoint-every-negative": (["ensemble", *SMALL, "--count", "4", "--checkpoint-every", "-1",
                                   "--out", "{tmp}/e"], "--checkpoint-every"),
    "beta-cut-nan": (["ensemble", *SMALL, "--count", "4", "--beta-cut", "nan", "--out", "{tmp}/e"], "--beta-cut"),
    "tail-window-reversed": (["ensemble", *SMALL, "--count", "4", "--tail-window", "5", "1",
                              "--out", "{tmp}/e"], "--tail-window"),
    "observables-empty": (["ensemble", *SMALL, "--count", "4", "--observables", ",", "--out", "{tmp}/e"],
                          "--observables"),
    "response-without-overload": (["ensemble", *SMALL, "--count", "4", "--observables", "response",
                                   "--out", "{tmp}/e"], "--overload"),
    "depth-range-past-depth": (["ensemble", *SMALL, "--count", "4", "--depth-range", "2", "9",
                                "--out", "{tmp}/e"], "--depth-range"),
    "count-zero": (["ensemble", *SMALL, "--count", "0", "--out", "{tmp}/e"], "--count"),
    "max-redraws-negative": (["sample", "--sampler", "exact", *SMALL, "--max-redraws", "-1",
                              "--out", "{tmp}/x.npz"], "--max-redraws"),
    "max-draws-negative": (["sample", *SMALL, "--max-draws", "-5", "--out", "{tmp}/x.npz"], "--max-draws"),
    "compensation-nan": (["sample", "--sampler", "uniform", *SMALL, "--compensation", "nan",
                          "--out", "{tmp}/x.npz"], "--compensation"),
    "lid-huge": (["sample", *SMALL, "--lid", "1e308", "--out", "{tmp}/x.npz"], "--lid"),
    "seed-negative": (["sample", *SMALL, "--seed", "-1", "--out", "{tmp}/x.npz"], "--seed"),
    "width-not-a-number": (["sample", "--width", "abc", "--mu", "0.4", "--out", "{tmp}/x.npz"], "--width"),
    "mu-not-a-number": (["sample", *SMALL[:4], "--mu", "x", "--out", "{tmp}/x.npz"], "--mu"),
    "choice-misspelt": (["sample", *SMALL, "--schedule", "conee", "--out", "{tmp}/x.npz"], "--schedule"),
    "missing-out": (["sample", *SMALL], "--out"),
    "unknown-flag": (["sample", *SMALL, "--nonsense", "--out", "{tmp}/x.npz"], "--nonsense"),
    "option-of-another-sampler": (["sample", *SMALL, "--chains", "3", "--out", "{tmp}/x.npz"], "--chains"),
    "unknown-sampler": (["sample", *SMALL, "--sampler", "nonsense", "--out", "{tmp}/x.npz"], "--sampler"),
    "heap-with-width": (["sample", "--geometry", "heap", "--base", "31", "--width", "5", "--mu", "0.4",
                         "--out", "{tmp}/x.npz"], "--width"),
    "slab-with-base": (["sample", *SMALL, "--base", "31", "--out", "{tmp}/x.npz"], "--base"),
    "mu-missing": (["sample", "--width", "4", "--depth", "5", "--out", "{tmp}/x.npz"], "--mu"),
    "overload-bead-negative": (["sample", *SMALL, "--overload", "-1", "3", "--out", "{tmp}/x.npz"], "--overload"),
    "disorder-seed-negative": (["sample", *SMALL, "--disorder", "2", "--disorder-seed", "-3",
                                "--out", "{tmp}/x.npz"], "--disorder-seed"),
}

#: Commands that must succeed: id -> (argv, a file they must write or None).
ACCEPTED = {
    "qmodel-without-mu": (["sample", "--sampler", "qmodel", "--width", "4", "--depth", "5", "--count", "2",
                           "--seed", "1", "--out", "{tmp}/q.npz"], "{tmp}/q.npz"),
    "qmodel-with-mu-notes-it": (["sample", "--sampler", "qmodel", *SMALL, "--out", "{tmp}/q2.npz"], "{tmp}/q2.npz"),
    "qmodel-ensemble-without-mu": (["ensemble", "--sampler", "qmodel", "--width", "4", "--depth", "5", "--count", "4",
                                    "--workers", "1", "--observables", "f", "--no-progress", "--out", "{tmp}/e.npz"],
                                   "{tmp}/e.npz"),
}

HEAP_STALL = ["--geometry", "heap", "--base", "31", "--mu", "0.4", "--bias", "1.275"]


def _run(argv, timeout=600):
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", os.pathsep.join(p for p in sys.path if p))
    return subprocess.run([sys.executable, "-m", "granlp.cli", *argv], capture_output=True, text=True,
                          timeout=timeout, env=env)


#: Cases also run as subprocesses in the default run (one or more per sub-command).
SUBPROCESS = ("check-rtol-nan", "charge-negative-layer", "charge-not-a-bead-of-the-heap", "compare-scale-inf",
              "show-dpi-huge", "slab-too-wide", "time-limit-negative", "workers-negative", "tail-window-reversed",
              "max-draws-negative", "seed-negative", "width-not-a-number", "missing-out", "option-of-another-sampler")


def _cases():
    cases = dict(REFUSED)
    cases.update({k: (argv, None) for k, (argv, _) in ACCEPTED.items()})
    cases["stall"] = (["sample", *HEAP_STALL, "--max-draws", "20000", "--out", "{tmp}/stall.npz"], None)
    cases["stall-feasible"] = (["feasible", *HEAP_STALL], None)
    cases["stall-ensemble"] = (["ensemble", *HEAP_STALL, "--max-draws", "20000", "--count", "2", "--workers", "1",
                                "--out", "{tmp}/stall.res"], None)
    return cases


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A folder with a valid network file ``ok.npz`` of a 4 x 5 slab."""
    tmp = tmp_path_factory.mktemp("cli_options")
    gl.SequentialBuilder(gl.Problem.create(gl.slab(4, 5), 0.3)).run(2, seed=1).save(tmp / "ok.npz")
    return tmp


def _argv(key, folder):
    sub = folder / key
    sub.mkdir(exist_ok=True)
    return [a.format(ok=folder / "ok.npz", tmp=sub) for a in _cases()[key][0]]


class _Done:
    """What a finished command gave: ``returncode``, ``stdout``, ``stderr``."""

    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture(scope="module")
def results(folder):
    """Every case run in this process through :func:`granlp.cli.main`."""
    import contextlib
    import io

    from granlp.cli import main

    out = {"_tmp": folder}
    for key in _cases():
        o, e = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
            code = main(_argv(key, folder))
        out[key] = _Done(code, o.getvalue(), e.getvalue())
    return out


def _subprocesses(keys, folder):
    def one(key):
        return key, _run(_argv(key, folder))

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(one, keys))


@pytest.fixture(scope="module")
def some_subprocesses(folder):
    return _subprocesses(SUBPROCESS + ("stall",), folder)


@pytest.fixture(scope="module")
def all_subprocesses(folder):
    return _subprocesses(tuple(_cases()), folder)


def _single_error_line(proc):
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("granlp: error: ")
    return lines[0]


def _refused(proc, case):
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    line = _single_error_line(proc)
    assert REFUSED[case][1] in line


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_refused_in_one_line_naming_the_option(results, case):
    _refused(results[case], case)


@pytest.mark.parametrize("case", SUBPROCESS)
def test_refused_on_the_real_command_line(some_subprocesses, case):
    _refused(some_subprocesses[case], case)


def test_stall_on_the_real_command_line(some_subprocesses):
    line = _single_error_line(some_subprocesses["stall"])
    assert "granlp feasible " + " ".join(HEAP_STALL) in line


@pytest.mark.slow
def test_every_case_on_the_real_command_line(results, all_subprocesses):
    for key, proc in all_subprocesses.items():
        assert proc.returncode == results[key].returncode, (key, proc.stderr)
        assert "Traceback" not in proc.stderr, key
        if key in REFUSED:
            _refused(proc, key)


def test_refusals_say_what_is_allowed(results):
    assert "(0, 1)" in results["check-rtol-nan"].stderr
    assert "0..49" in results["charge-layer-out-of-range"].stderr
    assert "0..14" in results["charge-column-out-of-range"].stderr
    assert "[10, 1200]" in results["show-dpi-huge"].stderr
    assert "at most 1e+08" in results["slab-too-wide"].stderr
    assert ">= 0" in results["max-redraws-negative"].stderr
    assert ">= 1" in results["max-draws-negative"].stderr
    assert "uniform" in results["option-of-another-sampler"].stderr  # whose option it is


def test_qmodel_needs_no_mu(results):
    proc = results["qmodel-without-mu"]
    assert proc.returncode == 0, proc.stderr
    nets = gl.load(results["_tmp"] / "qmodel-without-mu" / "q.npz")
    assert nets.sampler == "qmodel" and len(nets) == 2
    assert proc.stderr == ""


def test_qmodel_ensemble_needs_no_mu(results):
    proc = results["qmodel-ensemble-without-mu"]
    assert proc.returncode == 0, proc.stderr
    assert "4 qmodel networks" in proc.stdout


def test_qmodel_says_mu_plays_no_role(results):
    proc = results["qmodel-with-mu-notes-it"]
    assert proc.returncode == 0, proc.stderr
    assert "granlp: note: --mu" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("case", ["stall", "stall-ensemble"])
def test_stall_names_the_feasibility_check(results, case):
    proc = results[case]
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    line = _single_error_line(proc)
    assert "granlp feasible " + " ".join(HEAP_STALL) in line
    assert "--max-draws" in line and "max_draws" not in line


def test_the_suggested_check_proves_no_network_exists(results):
    assert results["stall-feasible"].returncode == 1
    assert "infeasible" in results["stall-feasible"].stdout


def test_summary_needs_no_mu(tmp_path):
    out = tmp_path / "e.res"
    proc = _run(["ensemble", *SMALL, "--count", "4", "--workers", "1", "--seed", "1", "--observables", "f",
                 "--out", str(out), "--no-progress"])
    assert proc.returncode == 0, proc.stderr
    proc = _run(["ensemble", "--summary", str(out)])
    assert proc.returncode == 0, proc.stderr
    assert "4/4 networks" in proc.stdout


# -- the Python API refuses the same values -----------------------------------------------
@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: gl.ContactLaw(True), "mu"),
        (lambda: gl.slab(4, 5, weight=None), "weight"),
        (lambda: gl.slab(4, 5, disorder=2, disorder_seed="a"), "disorder_seed"),
        (lambda: gl.slab(10**9, 100), "at most"),
        (lambda: gl.heap(10**9), "at most"),
        (lambda: gl.slab(4, 5, overload=(-1, 2.0)), "overload"),
        (lambda: gl.slab(4, 5, lid=1e308), "lid"),
    ],
)
def test_api_parameters(make, match):
    with pytest.raises(gl.InvalidParameterError, match=match):
        make()


def test_api_type_errors_are_typed():
    from granlp.errors import ParameterTypeError

    with pytest.raises(TypeError, match="weight"):
        gl.slab(4, 5, weight=None)
    with pytest.raises(ParameterTypeError, match="mu"):
        gl.ContactLaw("0.3")


@pytest.fixture(scope="module")
def small_problem():
    return gl.Problem.create(gl.slab(4, 5), 0.3)


def test_api_counts(small_problem):
    b = gl.SequentialBuilder(small_problem)
    with pytest.raises(gl.InvalidParameterError, match="count"):
        b.run(2.7)
    with pytest.raises(gl.InvalidParameterError, match="count must be an integer >= 1"):
        b.run(count=0)
    with pytest.raises(gl.InvalidParameterError, match="seed"):
        b.run(1, seed=-1)
    assert len(b.run(2.0, seed=1)) == 2  # an integer value is an integer


@pytest.mark.parametrize(
    "sampler, kwargs, match",
    [
        ("sequential", {"max_draws": -5}, "max_draws must be an integer >= 1"),
        ("sequential", {"k_start": 1.5}, "k_start"),
        ("sequential", {"local_reset": "no"}, "local_reset"),
        ("exact", {"max_redraws": -1}, "max_redraws must be an integer >= 0"),
        ("exact", {"fallback": "nonsense"}, "fallback must be one of"),
        ("uniform", {"compensation": float("nan")}, "compensation"),
        ("uniform", {"chains": 0}, "chains"),
        ("lp-vertex", {"time_limit": -1.0}, "time_limit"),
        ("qmodel", {"q_max": 2.0}, "q_max"),
    ],
)
def test_api_sampler_options(small_problem, sampler, kwargs, match):
    from granlp.samplers import get_sampler

    with pytest.raises(gl.InvalidParameterError, match=match):
        get_sampler(sampler)(small_problem, **kwargs)


def test_api_sampler_options_normalised(small_problem):
    b = gl.SequentialBuilder(small_problem, max_draws=1000.0, k_start=np.int64(2))
    assert type(b.max_draws) is int and b.max_draws == 1000 and b.k_start == 2
