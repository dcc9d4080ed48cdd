"""The built HTML book in a real browser: every chapter renders, shows its figures, has no error output,
and its formulas are typeset by the MathJax copy inside the build, with no network.

Run by ``make test`` after the test-profile build (``_build/test``); needs Debian's ``chromium`` and
``chromium-driver`` (installed by ``.ci/run``). Skipped, with the reason, when either is missing.
The browser resolves no host name but the local server's address, so a page that needs a CDN shows
its formulas as raw TeX here, as it would offline, and the math test fails.
"""

import functools
import http.server
import os
import re
import shutil
import threading
from pathlib import Path
from urllib.parse import urlparse

import pytest

ROOT = Path(__file__).resolve().parents[2]
HTML = Path(os.environ.get("LDPEND_BOOK_HTML", ROOT / "_build" / "test" / "_build" / "html"))
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")

# chapter page -> number of figures it must show
PAGES = {"book/intro.html": 0, "book/formulation.html": 1, "book/equilibria.html": 1, "book/descriptors.html": 1,
         "book/indicators.html": 1, "book/thresholds.html": 1, "book/results.html": 2, "book/fits.html": 1,
         "book/validation.html": 1,
         "book/errata.html": 0,
         "book/reproducibility.html": 0, "book/references.html": 0}

IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not IN_CI and not HTML.joinpath("index.html").exists(), reason=f"no built book at {HTML}"),
    pytest.mark.skipif(not IN_CI and (CHROMIUM is None or DRIVER is None),
                       reason="chromium and chromedriver are not installed (apt install chromium chromium-driver)"),
]


def test_browser_and_book_are_there():
    """In CI nothing is skipped: a missing browser or book is a failure, not a silent pass."""
    assert HTML.joinpath("index.html").exists(), f"no built book at {HTML}"
    assert CHROMIUM and DRIVER, "chromium and chromedriver must be installed (.ci/run installs them)"


@pytest.fixture(scope="module")
def server():
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(HTML))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-quic",
                 "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 # offline: every host name fails to resolve (the book is served from 127.0.0.1)
                 "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"):
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()


@pytest.mark.parametrize("page,n_figures", sorted(PAGES.items()))
def test_page_renders_with_figures_and_no_errors(server, browser, page, n_figures):
    browser.get(f"{server}/{page}")
    assert browser.title and "404" not in browser.title
    body = browser.find_element("tag name", "main").text
    assert len(body) > 200, "the page has (almost) no text"
    # every image has loaded and has a size
    images = browser.execute_script(
        "return Array.from(document.querySelectorAll('main img')).map(i => [i.complete, i.naturalWidth, i.src]);")
    assert all(done and width > 0 for done, width, _ in images), images
    figures = browser.execute_script("return document.querySelectorAll('main figure img, main .cell_output img').length;")
    assert figures >= n_figures
    # no error output of an executed cell, no Python traceback, no broken math
    errors = browser.execute_script(
        "return document.querySelectorAll('.output.error, .output.traceback, .output.stderr, .math .error').length;")
    assert errors == 0
    for needle in ("Traceback (most recent call last)", "Error:", "NameError", "ModuleNotFoundError"):
        assert needle not in body, needle
    if n_figures:
        captions = browser.execute_script("return Array.from(document.querySelectorAll('figcaption')).map(c => c.innerText);")
        assert captions and all(len(c) > 20 for c in captions)


# MathJax's startup promise resolves once the page's first typesetting is done; poll for it, since the
# deferred script (or a missing one) may not have run when the page's load event fires
WAIT_FOR_MATHJAX = """
const done = arguments[arguments.length - 1];
const start = Date.now();
(function poll() {
  const mj = window.MathJax;
  if (mj && mj.startup && mj.startup.promise) {
    mj.startup.promise.then(() => done("typeset"), (e) => done("error: " + e));
  } else if (Date.now() - start > 20000) {
    done("MathJax never started");
  } else {
    setTimeout(poll, 100);
  }
})();
"""

# main's text outside code and outside typeset formulas: TeX left there was never typeset
UNTYPESET_TEXT = """
const main = document.querySelector("main").cloneNode(true);
main.querySelectorAll("pre, code, .highlight, script, style, mjx-container").forEach((e) => e.remove());
return main.textContent;
"""

RAW_TEX = re.compile(r"\\\(|\\\)|\\\[|\\\]|\$\$|\\begin\{")


def _script_sources(html):
    return re.findall(r'<script[^>]*\ssrc="([^"]+)"', html)


@pytest.mark.parametrize("page", sorted(PAGES))
def test_page_loads_no_script_from_another_host(page):
    """The built pages load every script, MathJax's included, from the book itself, not from a CDN."""
    html = HTML.joinpath(page).read_text(encoding="utf-8")
    external = [src for src in _script_sources(html) if urlparse(src).scheme or src.startswith("//")]
    assert not external, f"{page} loads scripts from other hosts: {external}"
    mathjax = [src for src in _script_sources(html) if "mathjax" in src.lower()]
    if 'class="math' in html:  # Sphinx adds MathJax only to the pages with formulas
        assert mathjax, f"{page} has formulas and loads no MathJax script"
    for src in mathjax:
        assert HTML.joinpath(page).parent.joinpath(src.split("?")[0]).resolve().is_file(), f"{src} is not in the build"


@pytest.mark.parametrize("page", sorted(PAGES))
def test_page_math_is_typeset_offline(server, browser, page):
    """Every formula on the page is typeset by MathJax (no raw TeX in the text), with no network."""
    browser.get(f"{server}/{page}")
    n_math = browser.execute_script("return document.querySelectorAll('main .math').length;")
    if page != "book/references.html":  # every chapter has formulas; the bibliography has none
        assert n_math > 0, f"{page} has no formula"
    if n_math:
        state = browser.execute_async_script(WAIT_FOR_MATHJAX)
        assert state == "typeset", f"{page}: {state}"
        untypeset = browser.execute_script(
            "return Array.from(document.querySelectorAll('main .math'))"
            ".filter(e => !e.querySelector('mjx-container')).map(e => e.textContent.slice(0, 80));")
        assert not untypeset, f"{page}: formulas left as TeX: {untypeset[:5]}"
        rendered = browser.execute_script("return document.querySelectorAll('main mjx-container').length;")
        assert rendered >= n_math, f"{page}: {rendered} typeset formulas of {n_math}"
    raw = RAW_TEX.findall(browser.execute_script(UNTYPESET_TEXT))
    assert not raw, f"{page}: raw TeX delimiters in the text: {raw[:5]}"
