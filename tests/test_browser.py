"""Every committed report, opened from the file system in a real browser (headless Chromium,
Debian's ``chromium``, driven by playwright; no network): no console error, no failed request,
every image loaded, and the interactive 3D view drawn (its WebGL canvas not blank).

Skipped where no Chromium is installed (``pip install`` alone cannot bring one), unless
``REPRO_REQUIRE_BROWSER=1`` (set by ``.ci/run``, which installs it): then a missing browser fails.
"""

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REPORTS = ROOT / "reports"
CHROMIUM = os.environ.get("REPRO_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
# the probe's flags: no sandbox as root, no background connections on a closed network; WebGL in
# software (SwiftShader), which a headless machine without a GPU needs for the 3D view
FLAGS = ["--no-sandbox", "--disable-gpu-sandbox", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run", "--disable-quic", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]
#: the reports that must carry an interactive 3D view
INTERACTIVE = ("examples.html",)

if not CHROMIUM:
    if os.environ.get("REPRO_REQUIRE_BROWSER") == "1":
        raise RuntimeError("REPRO_REQUIRE_BROWSER=1 but no chromium is installed (apt-get install chromium)")
    pytest.skip("no Chromium installed (apt-get install chromium; .ci/run does)", allow_module_level=True)

sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright

PAGES = sorted(p.name for p in REPORTS.glob("*.html"))


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


def open_page(browser, path: Path):
    """Open ``path``; returns (page, problems): console errors, page errors and every request that
    failed or left the file system (aborted: the reports must work offline)."""
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    problems = []
    page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url}"))

    def offline(route):
        problems.append(f"request to the network: {route.request.url}")
        route.abort()

    page.route(lambda url: not url.startswith(("file:", "data:", "blob:")), offline)
    page.goto(path.resolve().as_uri(), wait_until="load")
    return page, problems


def blank(png: bytes) -> bool:
    """A screenshot with (almost) one colour: nothing drawn."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float64)
    return img.std() < 2.0 or len(np.unique(img)) < 8


def test_blank_tells_a_drawing_from_an_empty_canvas():
    from PIL import Image

    def png(a):
        buf = io.BytesIO()
        Image.fromarray(a.astype(np.uint8)).save(buf, format="PNG")
        return buf.getvalue()

    assert blank(png(np.full((40, 40), 255)))
    assert not blank(png(np.random.default_rng(0).integers(0, 255, (40, 40))))


def test_the_reports_are_there():
    assert "index.html" in PAGES and len(PAGES) >= 7, PAGES
    for name in INTERACTIVE:
        assert name in PAGES
    assert (REPORTS / "plotly.min.js").is_file(), "the shared plotly.js bundle (rule plotly_js) is missing"


@pytest.mark.parametrize("name", PAGES)
def test_report_opens_offline_without_errors(browser, name):
    page, problems = open_page(browser, REPORTS / name)
    try:
        images = page.evaluate("Array.from(document.images).map(i => [i.currentSrc.slice(0, 40), i.complete, "
                               "i.naturalWidth])")
        broken = [src for src, done, width in images if not (done and width > 0)]
        assert not broken, f"{name}: images not loaded: {broken}"
        n_plots = page.evaluate("document.querySelectorAll('.plotly-graph-div').length")
        if name in INTERACTIVE:
            assert n_plots >= 1, f"{name} has no interactive view"
        for i in range(n_plots):
            canvas = page.locator(".plotly-graph-div").nth(i).locator("canvas").first
            canvas.wait_for(state="visible", timeout=20000)
            page.wait_for_timeout(1000)  # WebGL in software draws after load
            assert not blank(canvas.screenshot()), f"{name}: the 3D view {i} is blank"
        assert not problems, f"{name}: " + "; ".join(problems[:5])
    finally:
        page.close()
