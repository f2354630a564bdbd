"""Every shipped example's ``report.html`` in a real headless browser: no console errors, no request
beyond the file itself, every image decodes, no horizontal scroll at 1280 px, the sections an engineer
needs are there. Chromium through Playwright, with the browser from the system package manager
(Playwright's own download is not used); skipped with the reason when neither is available.

The runs are cut to a few simulated seconds: the report's structure does not depend on the length.
"""
import os
import shutil
from pathlib import Path

import pytest

from drawbar.consists.scenario import load_file
from drawbar.service.runner import run_to_dir

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))
T_CAP_S = 2.0
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]
COMMON = ["summary", "inputs", "warnings", "envelope", "force-time", "loops", "force-map", "motion", "speed",
          "accelerations", "brake-level", "connections", "events"]
BY_KIND = {"collision": ["energy-budget", "ke-partition", "decel-pulse", "crush"], "braking": ["stopping"]}


def _browser_path() -> str | None:
    for p in (os.environ.get("DRAWBAR_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
              shutil.which("chromium-browser"), shutil.which("google-chrome")):
        if p and os.path.isfile(p) and os.access(p, os.X_OK):
            return p
    return None


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed (pip install playwright)")
    exe = _browser_path()
    if exe is None:
        pytest.skip("no Chromium found (apt-get install chromium, or set DRAWBAR_CHROMIUM)")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=FLAGS[1:], headless=True)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    pg = browser.new_page(viewport={"width": 1280, "height": 900})
    yield pg
    pg.close()


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_report_in_a_browser(path, page, tmp_path):
    sc, text = load_file(path)
    sc = sc.model_copy(update={"run": sc.run.model_copy(update={"t_end_s": min(sc.run.t_end_s, T_CAP_S)})})
    run_to_dir(sc, text, tmp_path / "run", None, mcap=False, rrd=False)
    report = (tmp_path / "run" / "report.html").resolve()
    url = report.as_uri()
    errors, requests = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    page.goto(url, wait_until="load")
    assert errors == []
    assert [u for u in requests if u != url and not u.startswith("data:")] == []
    images = page.evaluate("""async () => {
        const out = [];
        for (const img of document.images) {
            let ok = true;
            try { await img.decode(); } catch (e) { ok = false; }
            out.push([img.alt, ok && img.naturalWidth > 0 && img.naturalHeight > 0]);
        }
        return out;
    }""")
    assert len(images) >= 5 and all(ok for _, ok in images), images
    width = page.evaluate("[document.documentElement.scrollWidth, document.documentElement.clientWidth]")
    assert width[0] <= width[1], width  # no horizontal scroll at 1280 px
    ids = set(page.evaluate("Array.from(document.querySelectorAll('section[id]')).map(s => s.id)")
              + page.evaluate("Array.from(document.querySelectorAll('[id]')).map(s => s.id)"))
    missing = [s for s in COMMON + BY_KIND.get(sc.scenario.kind, []) if s not in ids]
    assert missing == [], missing
    assert "Largest tension 0.0 kN" not in page.content()
