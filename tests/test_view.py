"""`pug view`: the page is one self-contained file, and in a real headless browser
(Chromium driven by selenium) it draws the run and follows the scrubber.

The browser tests are skipped, with the reason, only where no Chromium and
chromedriver can be found (`.ci/run` installs them: apt packages chromium and
chromium-driver). With PUG_FIGURES=DIR set, the browser's screenshots of the viewer
and the new plot are written into DIR (docs/figures/ in the repository):

    PUG_FIGURES=docs/figures pytest tests/test_view.py
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import pytest
from conftest import ROVER_SKILLS, SCENARIOS

from pug.trace import read_records

FIGURES = os.environ.get("PUG_FIGURES")
pytestmark = pytest.mark.xdist_group("view")  # one browser and one set of pages under xdist


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    """Traces and pages of: the obstacle scenario with hand skills at level simulation
    (a motion-plan search with simulated paths), and the cart domain learning from
    scratch in the process world."""
    from click.testing import CliRunner

    from pug.cli import main

    out = tmp_path_factory.mktemp("view")
    runs = {
        "rover": [
            SCENARIOS / "avoid-obstacles.pug",
            "--kb",
            ROVER_SKILLS,
            "--no-learn",
            "--trace-level",
            "simulation",
        ],
        "cart": [SCENARIOS / "cart.pug", "--trace-level", "plans"],
    }
    made = {}
    for name, args in runs.items():
        trace = out / f"{name}.jsonl.gz"
        plot = out / f"{name}.png"
        ran = CliRunner().invoke(main, ["run", "-q", *map(str, args), "--trace", str(trace), "--plot", str(plot)])
        assert ran.exit_code in (0, 1), ran.output
        page = out / f"{name}.html"
        ran = CliRunner().invoke(main, ["view", str(trace), "-o", str(page)])
        assert ran.exit_code == 0, ran.output
        made[name] = (trace, page, plot)
    return made


def test_the_page_is_one_self_contained_file(pages):
    trace, page, _plot = pages["rover"]
    html = page.read_text(encoding="utf-8")
    assert "<script src" not in html and "<link" not in html and "@import" not in html
    assert not re.search(r"https?://", html), "no network addresses"
    assert "default-src 'none'" in html  # the page may not fetch anything
    data = json.loads(re.search(r'<script id="pug-data" type="application/json">(.*?)</script>', html, re.S).group(1))
    cycles = [r for r in read_records(trace) if r["type"] == "cycle"]
    assert len(data["cycles"]) == len(cycles) and data["world"] == "rover2d" and data["robots"] == ["R1"]
    assert data["plans"] and data["simulated"]
    assert oct(page.stat().st_mode & 0o777) != "0o600"


def test_view_errors_are_one_plain_line(pug_cli, tmp_path, pages):
    trace = pages["rover"][0]
    ran = pug_cli("view", trace, "-o", tmp_path / "missing" / "v.html")
    assert ran.code == 2 and "no such directory" in ran.stderr and "Traceback" not in ran.stderr
    ran = pug_cli("view", tmp_path / "none.jsonl", "-o", tmp_path / "v.html")
    assert ran.code == 2 and "cannot read trace" in ran.stderr


# ---------------------------------------------------------------- in a browser


def _browser():
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install '.[test]')")
    from selenium.webdriver.chrome.service import Service

    binary = next((shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
    driver_path = shutil.which("chromedriver")
    if binary is None or driver_path is None:
        pytest.skip("no Chromium and chromedriver on this machine (apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--window-size=1400,1150",
    ):
        options.add_argument(flag)
    profile = tempfile.mkdtemp(prefix="pug-chromium-")
    options.add_argument(f"--user-data-dir={profile}")
    options.binary_location = binary
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver_path), options=options), profile


@pytest.fixture(scope="module")
def browser():
    driver, profile = _browser()
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _open(browser, page):
    browser.get(page.as_uri())
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
    return browser.execute_script("return window.pugViewer.drawn")


def _scrub_to(browser, fraction):
    """Click the scrubber at a fraction of its width, as a user would."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    scrub = browser.find_element(By.ID, "scrub")
    width = scrub.size["width"]
    ActionChains(browser).move_to_element_with_offset(scrub, int((fraction - 0.5) * width), 0).click().perform()
    return browser.execute_script("return window.pugViewer.drawn")


def _pixel(browser, canvas_id, x, y):
    return browser.execute_script(
        "return Array.from(document.getElementById(arguments[0]).getContext('2d').getImageData(arguments[1], arguments[2], 1, 1).data)",
        canvas_id,
        round(x),
        round(y),
    )


def test_rover_page_draws_the_world_to_scale_and_follows_the_scrubber(browser, pages):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    trace, page, _plot = pages["rover"]
    records = read_records(trace)
    cycles = [r for r in records if r["type"] == "cycle"]
    first = _open(browser, page)
    assert first["cycle"] == 0 and first["world"]["kind"] == "rover2d"
    assert first["world"]["objects"] == 4 and first["world"]["pathPoints"] == 1
    # to scale: the robot is drawn where its true coordinates put it
    r1 = cycles[0]["entities"]["R1"]
    scale, pad, height = first["world"]["scale"], 24, 540
    assert first["world"]["robot"] == pytest.approx([pad + r1["x"] * scale, height - pad - r1["y"] * scale])
    red, green, blue, _ = _pixel(browser, "world", *first["world"]["robot"])
    assert blue > red and blue > green  # the robot's blue disc is there

    later = _scrub_to(browser, 0.5)
    k = later["cycle"]
    assert 0 < k < cycles[-1]["cycle"]
    assert later["world"]["pathPoints"] == k + 1  # the path so far
    at = cycles[k]["entities"]["R1"]
    assert later["world"]["robot"] == pytest.approx([pad + at["x"] * scale, height - pad - at["y"] * scale])
    assert later["timeline"]["cursor"] > first["timeline"]["cursor"]
    assert browser.find_element(By.ID, "cycle-label").text == f"cycle {k} of {cycles[-1]['cycle']}"
    beliefs = browser.find_element(By.ID, "beliefs").text
    assert "(robot-at ^id (R1 O4))" in beliefs

    browser.find_element(By.ID, "scrub").send_keys(Keys.ARROW_RIGHT)
    assert browser.execute_script("return window.pugViewer.drawn.cycle") == k + 1

    # a cycle where motion planning searched: candidates, the chosen set, simulated paths
    search = next(r for r in records if r["type"] == "plan" and r["mode"] == "search" and len(r["candidates"]) > 1)
    drawn = browser.execute_script(
        "window.pugViewer.setCycle(arguments[0]); return window.pugViewer.drawn", search["cycle"]
    )
    assert drawn["world"]["simulated"] == len(search["candidates"])
    plan = browser.find_element(By.ID, "plan").text
    assert "motion plan (search)" in plan and "chosen: " + " ".join(search["chosen"]) in plan
    assert "AND (move-to R1 O4)" in plan and "[run]" in plan
    assert "set by" in browser.find_element(By.ID, "controls").text
    kept = next(r for r in records if r["type"] == "plan" and r["mode"] == "kept" and r["cycle"] > search["cycle"])
    browser.execute_script("window.pugViewer.setCycle(arguments[0])", kept["cycle"])
    assert "kept from the search at cycle" in browser.find_element(By.ID, "plan").text
    if FIGURES:
        browser.save_screenshot(str(Path(FIGURES) / "viewer-rover.png"))
        shutil.copyfile(pages["rover"][2], Path(FIGURES) / "plot-avoid-obstacles.png")


def test_process_page_draws_time_series_with_a_cursor_and_learning_events(browser, pages):
    from selenium.webdriver.common.by import By

    trace, page, _plot = pages["cart"]
    cycles = [r for r in read_records(trace) if r["type"] == "cycle"]
    numeric = {
        f"{i} ^{a}"
        for c in cycles
        for i, attrs in c["entities"].items()
        for a, v in attrs.items()
        if isinstance(v, (int, float)) and not isinstance(v, bool)
    }
    first = _open(browser, page)
    assert first["world"] == {"kind": "process", "cursor": pytest.approx(38), "series": len(numeric)}
    events = browser.find_element(By.ID, "events").text
    assert "learned skill" in events and "learned concept" in events  # the cart learns at cycle 0
    later = _scrub_to(browser, 0.75)
    assert later["cycle"] > 0 and later["world"]["cursor"] > first["world"]["cursor"]
    red, green, blue, _ = _pixel(browser, "world", later["world"]["cursor"], 100)
    assert red > 150 and green < 120  # the red cursor line is drawn at the cycle
    if FIGURES:
        browser.save_screenshot(str(Path(FIGURES) / "viewer-cart.png"))
        shutil.copyfile(pages["cart"][2], Path(FIGURES) / "plot-cart.png")
