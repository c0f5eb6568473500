import numpy as np
import pytest

import granlp as gl
from granlp.cli import main


def test_sample_check_show(tmp_path, capsys):
    out = tmp_path / "n.npz"
    assert main(["sample", "--sampler", "sequential", "--geometry", "slab", "--width", "15", "--depth", "200",
                 "--mu", "0.4", "--count", "3", "--seed", "1", "--out", str(out)]) == 0
    assert "wrote 3 verified sequential" in capsys.readouterr().out
    assert main(["check", str(out)]) == 0
    assert "OK: 3 network(s) pass" in capsys.readouterr().out
    png = tmp_path / "m.png"
    assert main(["show", str(out), "--out", str(png)]) == 0
    assert png.stat().st_size > 1000
    nets = gl.load(out)
    assert nets.seed == 1 and len(nets) == 3
    # the file's networks are those of the API with the same seed
    api = gl.SequentialBuilder(nets.problem).run(3, seed=1)
    assert np.array_equal(api.s1, nets.s1)


def test_heap_and_options(tmp_path):
    out = tmp_path / "h.npz"
    assert main(["sample", "--geometry", "heap", "--base", "31", "--mu", "0.2", "--bias", "-1.275",
                 "--count", "2", "--seed", "3", "--out", str(out), "--fails-per-step", "4"]) == 0
    nets = gl.load(out)
    assert nets.geometry.kind == "heap" and nets.law.bias == -1.275
    assert nets.info["fails_per_step"] == 4


def test_tampered_copy_fails_check(tmp_path, capsys):
    out = tmp_path / "n.npz"
    main(["sample", "--width", "6", "--depth", "20", "--mu", "0.3", "--count", "2", "--seed", "5", "--out", str(out)])
    d = dict(np.load(out))
    d["s2"] = d["s2"].copy()
    d["s2"][1, 7, 2] += 0.01
    bad = tmp_path / "bad.npz"
    np.savez(bad, **d)
    capsys.readouterr()
    assert main(["check", str(bad)]) == 1
    msg = capsys.readouterr().out
    assert "FAIL: 1 of 2" in msg and "network 1" in msg


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--mu", "1.8"], "--mu must be a finite number in [0, 1.73205), got 1.8"),
        (["--mu", "0.2", "--bias", "2"], "--bias must be a finite number in (-2, 2), got 2"),
        (["--mu", "0.2", "--width", "0"], "width must be an integer >= 1"),
        (["--mu", "0.2", "--lid", "nan"], "finite"),
        (["--mu", "nan"], "finite"),
        (["--mu", "0.2", "--sampler", "nonsense"], "unknown sampler"),
    ],
)
def test_bad_input_is_one_clear_line(tmp_path, capsys, argv, match):
    code = main(["sample", "--out", str(tmp_path / "x.npz")] + argv)
    err = capsys.readouterr().err
    assert code == 2
    assert match in err
    assert err.count("\n") == 1 and "Traceback" not in err
