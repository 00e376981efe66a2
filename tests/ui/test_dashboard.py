"""The dashboard in real Chromium (Debian's chromium and chromedriver, `make test-browser`),
driven by Selenium against a real `viapoint serve` on a loopback port."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.service.conftest import Server, wait_for
from viapoint.experiments.benchmark import runs_of
from viapoint.experiments.references import best_known

pytestmark = pytest.mark.browser

SHOTS = Path(__file__).resolve().parents[2] / "docs" / "ui"
CHROMIUM_FLAGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage"]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    service = Server(tmp_path_factory.mktemp("ui") / "jobs.db", "--workers", "2")
    yield service
    service.stop()


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        pytest.fail("chromium and chromedriver are missing: run `make test-browser`, which installs them")
    options = Options()
    for flag in [*CHROMIUM_FLAGS, f"--user-data-dir={tmp_path_factory.mktemp('chromium')}"]:
        options.add_argument(flag)
    options.binary_location = shutil.which("chromium")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    driver.set_window_size(1280, 800)
    yield driver
    driver.quit()


def _css(driver, selector: str):
    return driver.find_elements("css selector", selector)


def _text(driver, selector: str) -> str:
    """The first match's text, or "" while the page has not drawn it (or is redrawing it)."""
    from selenium.common.exceptions import StaleElementReferenceException

    try:
        found = _css(driver, selector)
        return found[0].text if found else ""
    except StaleElementReferenceException:
        return ""


def _shot(driver, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    driver.execute_script("window.scrollTo(0, 0)")
    driver.save_screenshot(str(SHOTS / f"{name}.png"))


def _no_console_errors(driver, expected_status: str | None = None) -> None:
    """No error in the console; ``expected_status``: a response the test provoked on purpose
    (Chromium logs every 4xx as a failed resource)."""
    errors = [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"
              and not (expected_status and entry["source"] == "network" and expected_status in entry["message"])]
    assert not errors, errors


def test_a_batch_from_the_form_runs_live_and_compares_optimisers(server, browser):
    from selenium.webdriver.common.keys import Keys

    browser.get(server.url + "/")
    assert browser.current_url.endswith("/ui") or "/ui#" in browser.current_url
    wait_for(lambda: _css(browser, "#jobs-table"), timeout=20)
    browser.get(server.url + "/ui#/new")
    wait_for(lambda: _css(browser, "#new-batch"), timeout=20)
    _shot(browser, "new-batch")
    name = _css(browser, "#batch-name")[0]
    assert name.get_attribute("value") == "study"  # the form starts as the study's batch
    name.clear()
    name.send_keys("browser-test")
    for value in ("paper-elbow", "test1"):  # a smaller one for the test: two problems, two-link test2 and test3
        _css(browser, f'input[type=checkbox][value="{value}"]')[0].click()
    seeds = _css(browser, "#batch-seeds")[0]
    seeds.clear()
    seeds.send_keys("2")
    budget = _css(browser, "#batch-budget")[0]
    budget.clear()
    budget.send_keys("1500")
    # keyboard only: tab from the name to the submit button, then Enter
    name.click()
    for _ in range(80):
        if browser.switch_to.active_element.get_attribute("type") == "submit":
            break
        browser.switch_to.active_element.send_keys(Keys.TAB)
    assert browser.switch_to.active_element.text == "Submit batch"
    browser.execute_script("window.__sameDocument = true")
    browser.switch_to.active_element.send_keys(Keys.ENTER)
    wait_for(lambda: "#/batches/" in browser.current_url, timeout=20)
    batch_id = browser.current_url.rsplit("/", 1)[1]
    seen = set()

    def finished():  # read in one script: the view re-renders itself as jobs finish
        states, status = browser.execute_script(
            "return [[...document.querySelectorAll('#batch-jobs [data-state]')].map(e => e.dataset.state),"
            " document.querySelector('#batch-status')?.textContent || '']")
        seen.update(states)
        return status.startswith("finished")

    wait_for(finished, timeout=240, interval=0.2)
    assert browser.execute_script("return window.__sameDocument === true")  # updated without a reload
    assert seen & {"queued", "running"} and "succeeded" in seen
    batch = httpx.get(f"{server.url}/batches/{batch_id}").json()
    # a row per problem and optimiser (never pooled), and the scale-free ranking over them
    problems = {(j["scenario"], j["variant"]) for j in batch["jobs"]}
    assert len(problems) == 2 and len(batch["comparison"]) == 2 * len(batch["ranking"])
    for row in batch["comparison"]:
        problem = f'{row["scenario"]} {row["variant"]}'
        cells = [c.text for c in _css(browser, f'#comparison tr[data-optimizer="{row["optimizer"]}"]'
                                               f'[data-problem="{problem}"] td')]
        assert cells[0] == problem
        assert cells[2] == str(len([j for j in batch["jobs"] if j["optimizer"] == row["optimizer"]
                                    and (j["scenario"], j["variant"]) == (row["scenario"], row["variant"])]))
        assert cells[3] == f"{round(100 * row['success_rate'])} %"
        assert float(cells[4]) == pytest.approx(row["median_objective"], rel=1e-3)
        assert cells[5] == f"{100 * row['median_excess']:.2f} %"
        assert float(cells[6]) == pytest.approx(row["median_evaluations_to_1pct"], abs=0.5)
    for row in batch["ranking"]:
        cells = [c.text for c in _css(browser, f'#ranking tr[data-optimizer="{row["optimizer"]}"] td')]
        assert cells[1] == "2" and float(cells[5]) == pytest.approx(row["mean_rank"], abs=0.005)
    assert _css(browser, "#batch-csv")[0].text == "Jobs as CSV"
    # sortable: the median cost column ascending on a click, descending on the next
    header = _css(browser, "#comparison thead th")[4]
    for way in ("ascending", "descending"):
        header.click()
        costs = [float(c.text) for c in _css(browser, "#comparison tbody tr td:nth-child(5)")]
        assert costs == sorted(costs, reverse=way == "descending") and header.get_attribute("aria-sort") == way
    jobs = len(batch["jobs"])
    assert len(_css(browser, "#batch-convergence polyline")) == jobs
    problems = {(j["scenario"], j["variant"]) for j in batch["jobs"]}
    assert len(_css(browser, "#batch-convergence .convergence")) == len(problems) == 2  # one chart each
    assert len(_css(browser, "#batch-boxes g[data-box]")) == len(batch["ranking"])
    assert len(_css(browser, "#batch-front .front")) == len({(j["scenario"], j["variant"])
                                                               for j in batch["jobs"] if j["feasible"]})
    feasible = [j for j in batch["jobs"] if j["feasible"]]
    assert len(_css(browser, "#batch-front circle")) == len(feasible)
    # values on hover: each point's own T and f3, each box's median
    titles = [t.get_attribute("textContent") for t in _css(browser, "#batch-front circle title")]
    assert len(titles) == len(feasible) and all(": duration " in t and ", f3 " in t for t in titles)
    assert all("median" in t.get_attribute("textContent") for t in _css(browser, "#batch-boxes g[data-box] title"))
    # the ECDF panel counts what the benchmark's Python counts
    finished = [j for j in batch["jobs"] if j["status"] == "succeeded"]
    assert len(_css(browser, "#batch-ecdf polyline")) == len({j["optimizer"] for j in finished})
    drawn = browser.execute_script("return ecdfSeries(arguments[0]).map(s => [s.name, s.points.at(-1)[1]])", finished)
    as_results = [{"variant": f'{j["scenario"]}/{j["variant"]}', "optimizer": {"name": j["optimizer"]},
                   "seed": j["seed"], "feasible": j["feasible"], "objective": j["objective"], "history": j["history"],
                   "wall_time_s": j["wall_time_s"], "evaluations": j["evaluations"]} for j in finished]
    runs = runs_of(as_results, {}, best_known({}, as_results))
    for optimizer, share in drawn:
        mine = [r for r in runs if r.optimizer == optimizer]
        assert share == pytest.approx(np.mean([t is not None for r in mine for t in r.to_target.values()]))
    _shot(browser, "batch")
    browser.execute_script("document.querySelector('#batch-convergence').scrollIntoView()")
    browser.save_screenshot(str(SHOTS / "batch-charts.png"))
    browser.set_window_size(420, 800)  # a narrow window: the tables scroll, the plots stack
    time.sleep(0.5)
    _shot(browser, "batch-narrow")
    assert browser.execute_script("return document.documentElement.scrollWidth") <= 440
    browser.set_window_size(1280, 800)
    browser.get(f"{server.url}/ui#/batches")
    wait_for(lambda: _css(browser, f'tr[data-batch="{batch_id}"]'), timeout=20)
    _shot(browser, "batches")
    job_id = batch["jobs"][0]["id"]
    browser.get(f"{server.url}/ui#/jobs/{job_id}")
    wait_for(lambda: _css(browser, "#figure") and _css(browser, "#figure")[0].get_attribute("naturalWidth") not in
             (None, "0"), timeout=60)
    assert _css(browser, "#convergence polyline") and len(_css(browser, "#joints polyline")) == 2
    result = httpx.get(f"{server.url}/jobs/{job_id}").json()["result"]
    verdict = _css(browser, "#verdict")[0].text
    # what the page shows is the job's own verdict, and says feasible exactly when the result does
    assert verdict == result["verdict"]["summary"]
    assert verdict.split(":")[0] == ("feasible" if result["feasible"] else "infeasible")
    assert _css(browser, "#ended")[0].text == f"{batch['jobs'][0]['optimizer']} ended: {result['message']}"
    assert _css(browser, "#export-csv") and _css(browser, "#export-ros")  # the controller-rate exports
    assert _css(browser, "#export-urdf")  # and the robot model the plan was made with
    exported = browser.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        f"fetch('/jobs/{job_id}/export?rate=1000&format=json').then((r) => r.json()).then((m) => done(m.joint_names));")
    assert len(exported) == len(result["samples"]["q"][0])
    _shot(browser, "job")
    # the trajectory figure spans the page, not a thumbnail in one card
    figure = _css(browser, "#figure")[0]
    assert figure.size["width"] > 0.8 * _css(browser, "main")[0].size["width"]
    browser.execute_script("document.querySelector('#figure').scrollIntoView()")
    browser.save_screenshot(str(SHOTS / "job-figure.png"))
    # the plan in 3-D: meshcat's viewer in a sandboxed frame, the motion as long as the plan's
    _css(browser, "#open-3d")[0].click()
    wait_for(lambda: _css(browser, "iframe.view3d"), timeout=60)
    frame = _css(browser, "iframe.view3d")[0]
    assert frame.get_attribute("sandbox") == "allow-scripts"
    browser.switch_to.frame(frame)
    wait_for(lambda: browser.execute_script("return typeof viewer !== 'undefined' && viewer.animator.duration > 0"),
             timeout=30)
    names = browser.execute_script("const n = []; viewer.scene.traverse((o) => n.push(o.name)); return n")
    duration = browser.execute_script("return viewer.animator.duration")
    browser.switch_to.default_content()
    assert {"robot", "obstacles", "goal", "tool_path"} <= set(names)
    assert duration == pytest.approx(result["metrics"]["duration_s"], abs=1 / 30)
    time.sleep(1.0)
    browser.execute_script("document.querySelector('#view3d').scrollIntoView()")
    browser.save_screenshot(str(SHOTS / "job-3d.png"))
    # and a plan known to fail: two random points from the study's initial trajectory, which collides
    failing = httpx.post(f"{server.url}/jobs", json={"scenario": "paper-two-link", "variant": "test1",
                                                     "optimizer": {"name": "random"}, "budget": 2}).json()["id"]
    wait_for(lambda: httpx.get(f"{server.url}/jobs/{failing}").json()["status"] == "succeeded", timeout=120)
    result = httpx.get(f"{server.url}/jobs/{failing}").json()["result"]
    assert result["feasible"] is False
    browser.get(f"{server.url}/ui#/jobs/{failing}")
    wait_for(lambda: _css(browser, "#verdict"), timeout=60)
    verdict = _css(browser, "#verdict")[0].text
    assert verdict == result["verdict"]["summary"] and verdict.startswith("infeasible")
    _no_console_errors(browser)


def test_a_running_job_is_cancelled_from_the_jobs_table(server, browser):
    body = {"scenario": "paper-two-link", "variant": "test2", "optimizer": {"name": "random"}, "budget": 1_000_000,
            "samples": 1000}
    job_id = httpx.post(f"{server.url}/jobs", json=body).json()["id"]
    browser.get(f"{server.url}/ui#/jobs?status=running")
    row = f'#jobs-table tr[data-job="{job_id}"]'
    wait_for(lambda: _css(browser, f"{row} [data-state=running]") or browser.refresh(), timeout=60, interval=1)
    _css(browser, f'{row} button[data-cancel="{job_id}"]')[0].click()
    wait_for(lambda: _css(browser, f"{row} [data-state=cancelled]"), timeout=60)  # live, without a reload
    cancelled = httpx.get(f"{server.url}/jobs/{job_id}").json()
    assert cancelled["status"] == "cancelled"
    # the ended job is re-read in place: it stays on this running-only page, with the plan it kept
    objective = f"{row} td:nth-child(7)"
    wait_for(lambda: _text(browser, objective) not in ("", "–"), timeout=20)
    assert float(_css(browser, objective)[0].text) == pytest.approx(cancelled["result"]["objective"], rel=1e-3)
    # Delete asks first: dismissed, the job stays; accepted, it goes
    delete = f'{row} button[data-delete="{job_id}"]'
    wait_for(lambda: _css(browser, delete), timeout=20)
    _css(browser, delete)[0].click()
    assert "cannot be undone" in browser.switch_to.alert.text
    browser.switch_to.alert.dismiss()
    assert httpx.get(f"{server.url}/jobs/{job_id}").status_code == 200
    _css(browser, delete)[0].click()
    browser.switch_to.alert.accept()
    wait_for(lambda: httpx.get(f"{server.url}/jobs/{job_id}").status_code == 404, timeout=20)
    _no_console_errors(browser)


def test_a_running_jobs_page_names_its_stage_and_a_cancel_keeps_the_stages_plan(server, browser):
    """CMA-ES's 200,000-evaluation obstacle-free warm start, followed live on the job's page and
    in the table; cancelled from the page, the job keeps the stage's plan, not the colliding start."""
    body = {"scenario": "paper-elbow", "variant": "test3", "optimizer": {"name": "cmaes"}, "budget": 500_000}
    job_id = httpx.post(f"{server.url}/jobs", json=body).json()["id"]
    wait_for(lambda: (httpx.get(f"{server.url}/jobs/{job_id}").json()["progress"] or {}).get("stage"), timeout=60)
    browser.get(f"{server.url}/ui#/jobs/{job_id}")
    wait_for(lambda: "evaluations" in _text(browser, "#stage"), timeout=30)
    assert _css(browser, "#stage")[0].text.startswith("stage: warm start (obstacle-free), 40 % of the budget: ")
    _css(browser, "#cancel-job")[0].click()
    wait_for(lambda: httpx.get(f"{server.url}/jobs/{job_id}").json()["status"] == "cancelled", timeout=60)
    result = httpx.get(f"{server.url}/jobs/{job_id}").json()["result"]
    assert result["objective"] < result["initial_objective"] / 100
    _no_console_errors(browser)


def test_the_jobs_table_lists_newest_first_and_marks_an_infeasible_plan(server, browser):
    """A finished job shows its result's evaluation count; a plan that collides says
    ``succeeded · infeasible``, not a green ``succeeded``; the newest job is the first row."""
    bodies = [{"scenario": "paper-two-link", "variant": "test1", "optimizer": {"name": "random"}, "budget": 2},
              {"scenario": "paper-two-link", "variant": "test2", "optimizer": {"name": "cmaes"}, "budget": 150}]
    ids = [httpx.post(f"{server.url}/jobs", json=body).json()["id"] for body in bodies]
    for job_id in ids:
        wait_for(lambda job_id=job_id: httpx.get(f"{server.url}/jobs/{job_id}").json()["status"] == "succeeded",
                 timeout=120)
    results = [httpx.get(f"{server.url}/jobs/{job_id}").json()["result"] for job_id in ids]
    assert results[0]["feasible"] is False and results[1]["feasible"] is True
    browser.get(f"{server.url}/ui#/jobs")
    wait_for(lambda: _css(browser, f'#jobs-table tr[data-job="{ids[1]}"]'), timeout=20)
    first = _css(browser, "#jobs-table tbody tr")[0]
    assert first.get_attribute("data-job") == ids[1]
    cells = lambda job_id: [c.text for c in _css(browser, f'#jobs-table tr[data-job="{job_id}"] td')]  # noqa: E731
    assert cells(ids[0])[4] == "succeeded · infeasible" and cells(ids[1])[4] == "succeeded"
    assert cells(ids[0])[5] == f"{results[0]['evaluations']} evals"
    assert cells(ids[1])[5] == f"{results[1]['evaluations']} evals"
    _shot(browser, "jobs")
    _no_console_errors(browser)


def test_bad_form_input_is_shown_beside_its_field(server, browser):
    browser.get(f"{server.url}/ui#/new")
    wait_for(lambda: _css(browser, "#new-batch"), timeout=20)
    seeds = _css(browser, "#batch-seeds")[0]
    seeds.clear()
    seeds.send_keys("0")
    _css(browser, "#new-batch button[type=submit]")[0].click()
    message = wait_for(lambda: _text(browser, "#error-seeds"), timeout=20)
    assert "greater than or equal to 1" in message
    assert seeds.get_attribute("aria-invalid") == "true"
    _no_console_errors(browser, expected_status="422")
    # a variant none of the ticked scenarios has is named beside the variants, before anything is sent
    browser.refresh()
    wait_for(lambda: _css(browser, "#new-batch"), timeout=20)
    label = _css(browser, 'input[type=checkbox][name=variants][value="avoid"]')[0].find_element("xpath", "..")
    assert "iiwa-reach" in label.text and "paper-elbow" not in label.text  # the scenarios that have it
    label.click()
    _css(browser, "#new-batch button[type=submit]")[0].click()
    message = wait_for(lambda: _text(browser, "#error-variants"), timeout=20)
    assert message.startswith("variant avoid: none of the ticked scenarios has it (iiwa-reach")
    assert "#/new" in browser.current_url  # nothing was submitted
    # an ng: optimiser without its name is refused beside the optimisers
    label.click()
    _css(browser, "#ng-pick")[0].click()
    _css(browser, "#new-batch button[type=submit]")[0].click()
    assert wait_for(lambda: _text(browser, "#error-optimizers"), timeout=20).startswith("ng: name a Nevergrad")
    # each optimiser's placeholder shows its own options
    bfgs = _css(browser, 'input[name="options-bfgs"]')[0].get_attribute("placeholder")
    cmaes = _css(browser, 'input[name="options-cmaes"]')[0].get_attribute("placeholder")
    assert bfgs != cmaes and "popsize" not in bfgs


def test_a_batch_mixes_scenarios_whose_variants_differ(server, browser):
    """The study arms' test1–test3 and the iiwa's avoid in one batch from the form: each variant
    runs on the ticked scenarios that have it, nowhere else."""
    browser.get(f"{server.url}/ui#/new")
    browser.refresh()  # a fresh form, whatever the page was left with
    wait_for(lambda: _css(browser, "#new-batch"), timeout=20)
    for value in ("iiwa-reach", "avoid"):
        _css(browser, f'input[type=checkbox][value="{value}"]')[0].click()
    for field, value in (("#batch-seeds", "1"), ("#batch-budget", "5")):
        _css(browser, field)[0].clear()
        _css(browser, field)[0].send_keys(value)
    _css(browser, "#new-batch button[type=submit]")[0].click()
    wait_for(lambda: "#/batches/" in browser.current_url, timeout=20)
    batch = httpx.get(f"{server.url}/batches/{browser.current_url.rsplit('/', 1)[1]}").json()
    problems = {(job["scenario"], job["variant"]) for job in batch["jobs"]}
    assert problems == {(s, v) for s in ("paper-two-link", "paper-elbow") for v in ("test1", "test2", "test3")} | {
        ("iiwa-reach", "avoid")}
    httpx.delete(f"{server.url}/batches/{batch['id']}")
    _no_console_errors(browser)


def test_a_keyed_service_asks_for_its_key_and_keeps_it_in_the_session(tmp_path, browser):
    keyed = Server(tmp_path / "keyed.db", "--workers", "1", "--api-key", "s3cret-key")
    try:
        browser.get(f"{keyed.url}/ui#/jobs")
        key = wait_for(lambda: [k for k in _css(browser, "#api-key") if k.is_displayed()], timeout=20)[0]
        assert not _css(browser, "#jobs-table")
        key.send_keys("s3cret-key")
        _css(browser, "#key-form button")[0].click()
        wait_for(lambda: _css(browser, "#jobs-table"), timeout=20)
        assert browser.execute_script("return sessionStorage.getItem('viapoint-key')") == "s3cret-key"
        assert browser.execute_script("return localStorage.length") == 0
    finally:
        keyed.stop()
        browser.execute_script("sessionStorage.clear()")
