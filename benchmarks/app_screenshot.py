"""Screenshot of the app on the default models (docs/app.png), through Debian's headless Chromium.

    python benchmarks/app_screenshot.py
"""

from __future__ import annotations

import shutil
import socket
import time
from pathlib import Path

from jaxbody.app.server import BodyApp
from jaxbody.model.file import load_model

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def main():
    from playwright.sync_api import sync_playwright

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = BodyApp({sex: load_model(sex=sex) for sex in ("female", "male")}, port=port, environment_map=False)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=FLAGS, headless=True)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(app.url)
            page.wait_for_function("document.querySelectorAll('[role=slider]').length >= 19", timeout=120_000)
            form = page.locator("input[value='height=165cm weight=60kg']").element_handle()
            form.fill("height=168cm weight=72kg chest=100cm")
            form.press("Enter")
            page.get_by_role("button", name="Predict").click()
            page.get_by_text("Predicted from").wait_for(timeout=60_000)
            time.sleep(3)  # let software WebGL draw the new mesh
            page.screenshot(path=str(ROOT / "docs" / "app.png"))
            browser.close()
    finally:
        app.stop()
    print(ROOT / "docs" / "app.png")


if __name__ == "__main__":
    main()
