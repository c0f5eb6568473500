import re
import warnings

import pytest

import granlp as gl
from granlp.cli import main
from granlp.compare import chain_verdict, compare, describe_problem, write_report
from granlp.observables import ContactStatus


def test_contact_status_frictionless_and_builder():
    flat = gl.SequentialBuilder(gl.Problem.create(gl.slab(6, 20), 0.0)).run(2, seed=1)
    c = ContactStatus().accumulate(flat)
    op, ed = c.fraction_open(), c.fraction_at_limit()
    assert op.value == 0.0 and ed.value == 1.0  # mu = 0: every contact sits on its (single) edge
    nets = gl.SequentialBuilder(gl.Problem.create(gl.slab(6, 20), 0.4)).run(4, seed=1)
    c = ContactStatus().accumulate(nets)
    op, ed = c.fraction_open(), c.fraction_at_limit()
    assert op.value == 0.0 and ed.value < 1e-3  # uniform draws never land exactly on an edge


def test_compare_report(tmp_path):
    pb = gl.Problem.create(gl.slab(10, 40), 0.3)
    res = compare(pb, counts={"sequential": 40, "qmodel": 40, "no-such": 3}, seed=2, workers=1)
    assert [r["sampler"] for r in res.rows] == ["sequential", "qmodel"]
    assert any("no-such" in n for n in res.notes)
    path = write_report(res, tmp_path)
    text = open(path).read()
    assert "| sequential | 40 |" in text and "pf.png" in text
    assert (tmp_path / "pf.png").stat().st_size > 5000 and (tmp_path / "report.html").exists()
    # the same seed gives the same table
    again = compare(pb, counts={"sequential": 40, "qmodel": 40}, seed=2, workers=1)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "s/network"} for r in rows]  # noqa: E731
    assert strip(again.rows) == strip(res.rows)


def test_compare_cli(tmp_path, capsys):
    assert main(["compare", "--quick", "--samplers", "sequential", "qmodel", "--scale", "0.1", "--workers", "1",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| sequential | 200 |" in out and "| qmodel | 200 |" in out


def test_compare_resumes_from_its_checkpoints(tmp_path):
    """With a checkpoint folder each sampler saves its run; the same call again
    resumes (nothing left to draw) and gives the same table; a sampler's row is the
    same alone and with two worker processes."""
    pb = gl.Problem.create(gl.slab(8, 20), 0.3)
    counts = {"sequential": 30, "qmodel": 30}
    strip = lambda rows: [{k: v for k, v in r.items() if k != "s/network"} for r in rows]  # noqa: E731
    plain = compare(pb, counts=counts, seed=5, workers=1)
    first = compare(pb, counts=counts, seed=5, workers=1, checkpoint_dir=tmp_path / "ckpt")
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["qmodel.ckpt", "sequential.ckpt"]
    again = compare(pb, counts=counts, seed=5, workers=1, checkpoint_dir=tmp_path / "ckpt")
    assert strip(first.rows) == strip(plain.rows) == strip(again.rows)
    assert [r["networks"] for r in again.provenance["samplers"]] == [30, 30]
    # a sampler's stream depends neither on the others run with it nor on the workers
    alone = compare(pb, counts={"qmodel": 30}, seed=5, workers=2)
    assert alone.provenance["samplers"][0]["workers"] == 2
    for bad in (0, 1.5, "2"):
        with pytest.raises(gl.InvalidParameterError, match="workers must be an integer >= 1"):
            compare(pb, counts={"qmodel": 2}, workers=bad)
    assert strip(alone.rows) == strip(plain.rows)[1:]


def test_compare_cli_sizes(tmp_path, capsys):
    from granlp.compare import PAPER, SIZES

    assert SIZES["paper"] is PAPER and (PAPER["width"], PAPER["depth"], PAPER["mu"]) == (15, 1000, 0.4)
    out = tmp_path / "paper"
    assert main(["compare", "--size", "paper", "--samplers", "sequential", "--scale", "0.001", "--resume",
                 "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| sequential | 5 |" in text
    assert "15 x 1000 slab" in (out / "report.md").read_text() and (out / "checkpoints" / "sequential.ckpt").exists()


def _tiny_uniform_compare():
    pb = gl.Problem.create(gl.slab(6, 10), 0.4)
    opts = {"uniform": {"chains": 2, "thin": 60, "burn_in": 60}}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no raw warning line reaches the user
        return compare(pb, counts={"sequential": 20, "uniform": 8}, seed=3, options=opts, command="granlp compare --test",
                       workers=1)


def test_compare_report_provenance_and_same_content(tmp_path):
    res = _tiny_uniform_compare()
    assert res.title == "Sampler comparison: 6 x 10 slab, free surface, mu = 0.4, b = 0"
    verdict = res.diagnostics["uniform"]
    assert verdict["converged"] in (True, False)
    assert verdict["verdict"].startswith(("uniform chains: converged", "uniform chains: NOT converged"))
    assert any(n.startswith("uniform chains: ") for n in res.notes)
    path = write_report(res, tmp_path)
    md = open(path, encoding="utf-8").read()
    page = open(tmp_path / "report.html", encoding="utf-8").read()
    text = re.sub(r"<[^>]+>", " ", page)
    import html as _html

    text = _html.unescape(text)
    prov = res.provenance
    for must in ("granlp", gl.__version__, "granlp compare --test", "root seed", "spawn_key=(3,)",
                 "thin=60", "burn_in=60", "s wall", "s CPU", prov["date"], prov["platform"],
                 "delete-one-group jackknife", res.title, verdict["verdict"]):
        assert must in md, must
        assert must in text, must
    assert "{'width'" not in md and "{'width'" not in page
    assert md.count("](pf.png)") == 1 and "src='pf.png'" in page and "src='beta.png'" in page
    for r in prov["samplers"]:
        assert r["wall_seconds"] > 0 and r["networks"] > 0


def test_chain_verdict_lines():
    """One line-maker for every verdict; the old compare.chain_verdict only wraps it."""
    import pytest

    from granlp.diagnostics import convergence_verdict

    with pytest.warns(DeprecationWarning):
        ok, line = chain_verdict({"max_rhat": 1.003, "min_ess_bulk": 704.0, "chains": 4, "per_chain": 500})
    assert ok is True and line == "chains: converged (max R-hat 1.003, min bulk ESS 704 of 2000)"
    with pytest.warns(DeprecationWarning):
        ok, line = chain_verdict({"max_rhat": 1.07, "min_ess_bulk": 40.0, "chains": 4})
    assert ok is False and line.startswith("chains: NOT converged (max R-hat 1.070 > 1.01")
    with pytest.warns(DeprecationWarning):
        ok, line = chain_verdict({"note": "fewer than 4 networks per chain"})
    assert ok is None and line == convergence_verdict({"note": "fewer than 4 networks per chain"})


def test_describe_problem():
    assert describe_problem(gl.Problem.create(gl.slab(15, 1000), 0.4)) == "15 x 1000 slab, free surface, mu = 0.4, b = 0"
    text = describe_problem(gl.Problem.create(gl.heap(11, lid=1.0), 0.2, 1.275))
    assert text.startswith("heap of base 11 (") and "lid C0 = 1" in text and text.endswith("mu = 0.2, b = 1.275")
    text = describe_problem(gl.Problem.create(gl.slab(8, 10, overload=(3, 10.0), weight=0.0), 0.4))
    assert "overload dC0 = 10 on top bead 3" in text and "bead weight 0" in text
