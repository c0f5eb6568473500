"""The HTML report of ``granlp compare`` as a reader's browser shows it.

Headless Chromium (Debian's ``chromium`` and ``chromium-driver``, installed by
``.ci/run``) driven by selenium: the table has a row per sampler, every image loads
(``naturalWidth > 0``), the console has no error.  Skips where no browser exists.
"""

import importlib.util
import pathlib

import pytest

import granlp as gl
from granlp.compare import compare, write_report

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _browser_module():
    spec = importlib.util.spec_from_file_location("report_browser", ROOT / "scripts" / "report_browser.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


rb = _browser_module()
chromium, chromedriver = rb.find_browser()
pytestmark = pytest.mark.skipif(chromium is None or chromedriver is None,
                                reason="no Chromium/chromedriver (apt-get install chromium chromium-driver)")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    res = compare(gl.Problem.create(gl.slab(6, 12), 0.4), counts={"sequential": 20, "qmodel": 20}, seed=1,
                  command="granlp compare (browser test)", workers=1)
    write_report(res, out)
    return out / "report.html", res


def test_report_renders_in_chromium(report, tmp_path):
    pytest.importorskip("selenium")
    path, res = report
    browser = rb.open_browser(tmp_path / "profile")
    try:
        seen = rb.inspect_report(browser, path)
        # a broken image is reported on the console as well: check the check
        (tmp_path / "broken.html").write_text("<!doctype html><title>t</title><img src='missing.png'>")
        broken = rb.inspect_report(browser, tmp_path / "broken.html")
    finally:
        browser.quit()
    assert seen["title"] == res.title
    assert seen["rows"] == len(res.rows) == 2
    assert "sigma_f" in seen["headers"] and "s/network" in seen["headers"]
    assert sorted(i["src"] for i in seen["images"]) == ["beta.png", "pf.png"]
    for img in seen["images"]:
        assert img["complete"] and img["width"] > 0, img
    assert seen["errors"] == []
    assert broken["images"][0]["width"] == 0 and broken["errors"]
