"""Screenshots of the MLflow UI as a person sees it: the four_case runs table and the chart of
the centre policy's reward against iteration for the four cases.

A manual check, not a test (it needs Chromium and Playwright, which `make install` does not
install): with `make ui` (or `mlflow ui`) serving the store on BASE_URL,

    pip install playwright   # any environment; it drives the system's Chromium
    python tools/ui_screenshots.py http://127.0.0.1:5000 docs/images

MLflow 3.18's UI opens an experiment in the mode of its GenAI / Model training switch (kept in
the browser; GenAI the first time), so the links here carry `workflowType=machine_learning`.
"""

from __future__ import annotations

import json
import sys
import urllib.request
from pathlib import Path

from playwright.sync_api import sync_playwright

METRIC = "adapt/centre_reward_pct"


def experiment_id(base: str, name: str) -> str:
    url = f"{base}/ajax-api/2.0/mlflow/experiments/get-by-name?experiment_name={name}"
    with urllib.request.urlopen(url, timeout=30) as response:
        return json.load(response)["experiment"]["experiment_id"]


def main(base: str, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    four_case = experiment_id(base, "four_case")
    runs_url = f"{base}/#/experiments/{four_case}/runs?workflowType=machine_learning"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1600, "height": 900})
        page.goto(runs_url)
        # The sweep's parent run is collapsed: its nesting button opens its four jobs.
        # The assistant's side panel would take a third of the page.
        page.get_by_role("button", name="Close").first.click(timeout=60_000)
        parent = page.locator("[role=gridcell][col-id='attributes.`Run Name`']").first
        parent.wait_for(timeout=60_000)
        parent.locator("button").first.click()
        page.get_by_text("adapt-bojarski-demo-T").wait_for(timeout=30_000)
        page.screenshot(path=str(out / "ui_four_case_runs.png"))
        # The chart view, filtered to the one metric.
        page.locator("label:has(input[value=CHART])").click()
        page.get_by_placeholder("Search metric charts").fill(METRIC)
        page.wait_for_timeout(5_000)
        page.screenshot(path=str(out / "ui_four_case_centre_reward.png"))
        browser.close()
    print(f"wrote {out / 'ui_four_case_runs.png'} and {out / 'ui_four_case_centre_reward.png'}")


if __name__ == "__main__":
    main(sys.argv[1].rstrip("/"), Path(sys.argv[2]))
