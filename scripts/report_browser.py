"""Open a ``granlp compare`` HTML report in headless Chromium: check it, screenshot it.

    python scripts/report_browser.py compare-report/report.html                  # check
    python scripts/report_browser.py compare-report/report.html --png shot.png   # and screenshot

The check is what a reader's browser does: the page loads, the table has a row per
sampler, every image loads (``naturalWidth > 0``), and the console has no error.
Needs Chromium and its driver (Debian: ``apt-get install chromium chromium-driver``)
and selenium (``pip install -e ".[test]"``).  ``tests/test_report_browser.py`` calls
the same functions and skips where no browser exists.
"""

import argparse
import os
import pathlib
import shutil
import sys
import tempfile

__all__ = ["find_browser", "open_browser", "inspect_report"]

#: Flags for a quiet, reproducible headless browser (no network, no profile).
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run",
                  "--disable-dev-shm-usage")


def find_browser():
    """Paths of the Chromium binary and of chromedriver, or None where missing.

    Returns
    -------
    (str or None, str or None)
    """
    chromium = next((p for p in (shutil.which("chromium"), shutil.which("chromium-browser"),
                                 "/usr/bin/chromium") if p and os.path.exists(p)), None)
    driver = next((p for p in (shutil.which("chromedriver"), "/usr/bin/chromedriver")
                   if p and os.path.exists(p)), None)
    return chromium, driver


def open_browser(profile, width=1400, height=1000):
    """A headless Chromium driven by selenium, with a fresh profile in ``profile``.

    Parameters
    ----------
    profile : str or path
        An empty folder for ``--user-data-dir``.
    width, height : int
        Window size in CSS pixels.

    Returns
    -------
    selenium.webdriver.Chrome
        Quit it when done.
    """
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chromium, driver = find_browser()
    if chromium is None or driver is None:
        raise RuntimeError("no Chromium or chromedriver found (Debian: apt-get install chromium chromium-driver)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for flag in CHROMIUM_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={os.fspath(profile)}")
    opts.add_argument(f"--window-size={width},{height}")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(options=opts, service=Service(executable_path=driver))


def inspect_report(browser, path):
    """Load a report and read what a reader would see.

    Parameters
    ----------
    browser : selenium.webdriver.Chrome
    path : str or path
        The ``report.html`` file.

    Returns
    -------
    dict
        ``title`` (str), ``rows`` (body rows of the first table, int), ``headers``
        (its column names, list of str),
        ``images`` (list of ``{"src", "complete", "width"}``, ``width`` being the
        natural width in pixels), ``errors`` (console messages of level SEVERE).
    """
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(pathlib.Path(path).resolve().as_uri())
    WebDriverWait(browser, 20).until(lambda b: b.execute_script(
        "return document.readyState === 'complete' && Array.from(document.images).every(i => i.complete)"))
    images = browser.execute_script(
        "return Array.from(document.images).map(i => ({src: i.getAttribute('src'), complete: i.complete,"
        " width: i.naturalWidth}))")
    # the first table is the comparison (the provenance table follows)
    headers = browser.execute_script(
        "const t = document.querySelector('table'); return t ? Array.from(t.querySelectorAll('th')).map(h => h.textContent) : []")
    rows = browser.execute_script(
        "const t = document.querySelector('table tbody'); return t ? t.rows.length : 0")
    errors = [e["message"] for e in browser.get_log("browser") if e.get("level") == "SEVERE"]
    return {"title": browser.title, "rows": rows, "headers": headers, "images": images, "errors": errors}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("report", help="report.html of granlp compare")
    ap.add_argument("--png", help="write a screenshot of the whole page to this file")
    ap.add_argument("--width", type=int, default=1400, help="window width in CSS pixels (default 1400)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as profile:
        b = open_browser(profile, width=args.width)
        try:
            seen = inspect_report(b, args.report)
            if args.png:
                height = b.execute_script("return document.documentElement.scrollHeight")
                b.set_window_size(args.width, height + 20)
                b.save_screenshot(args.png)
        finally:
            b.quit()
    bad = [i["src"] for i in seen["images"] if not (i["complete"] and i["width"] > 0)]
    print(f"{seen['title']}: {seen['rows']} table rows, {len(seen['images'])} images "
          f"({len(bad)} not loaded), {len(seen['errors'])} console errors")
    for e in seen["errors"]:
        print("  console:", e)
    if args.png:
        print(f"wrote {args.png}")
    return 1 if bad or seen["errors"] or seen["rows"] == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
