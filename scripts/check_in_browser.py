"""Open a lab notebook in a real JupyterLab in headless Chromium, Run All, optionally drag.

Not part of the test suite (it needs a browser): the widget tests synthesise mouse events
headlessly. This script is how we look at what a reader sees. It needs Debian's chromium
(`apt-get install chromium`) and the `playwright` Python package in any environment
(`python -m venv /tmp/pw && /tmp/pw/bin/pip install playwright`); `playwright install` is not
needed, the system browser is used.

    /tmp/pw/bin/python scripts/check_in_browser.py 06-explorer.ipynb --out /tmp/browser \
        --drag 0.339 0.334 0.214 0.334

`--drag FX FY TX TY` presses at (FX, FY) and releases at (TX, TY), as fractions of the first
ipympl canvas, moving in 20 steps 60 ms apart (ipympl throttles motion events). Screenshots:
OUT/page.png, OUT/figure-before.png and OUT/figure-after.png. The notebooks are copied to a
temporary folder first, so the repository's committed outputs are never touched.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import socket
import subprocess
import tempfile
import time

from playwright.sync_api import sync_playwright

REPO = Path(__file__).resolve().parent.parent


def lab_settings(root: Path) -> dict:
    """Private settings folders: no virtual scrolling, no news or update toasts."""
    settings = root / "settings"
    for ext, name, value in [
        ("notebook-extension", "tracker", {"windowingMode": "none"}),
        ("apputils-extension", "notification", {"fetchNews": "false", "checkForUpdates": False}),
    ]:
        folder = settings / "@jupyterlab" / ext
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{name}.jupyterlab-settings").write_text(json.dumps(value))
    return dict(os.environ, JUPYTERLAB_SETTINGS_DIR=str(settings),
                JUPYTERLAB_WORKSPACES_DIR=str(root / "ws"), JUPYTER_CONFIG_DIR=str(root / "cfg"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("notebook", help="a notebook file name in notebooks/")
    ap.add_argument("--out", default="browser-check", help="folder for the screenshots")
    ap.add_argument("--drag", nargs=4, type=float, metavar=("FX", "FY", "TX", "TY"))
    ap.add_argument("--port", type=int, default=8899)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="lmcore-browser-"))
    shutil.copytree(REPO / "notebooks", work / "notebooks")
    server = subprocess.Popen(
        [str(REPO / ".venv" / "bin" / "jupyter"), "lab", "--no-browser", "--allow-root",
         "--ip=127.0.0.1", f"--port={args.port}", "--IdentityProvider.token=",
         "--ServerApp.password=", f"--ServerApp.root_dir={work}"],
        env=lab_settings(work), stdout=open(out / "server.log", "w"), stderr=subprocess.STDOUT)
    try:
        for _ in range(120):
            try:
                socket.create_connection(("127.0.0.1", args.port), 1).close()
                break
            except OSError:
                time.sleep(0.5)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=[
                "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run"])
            page = browser.new_page(viewport={"width": 1500, "height": 1100})
            page.goto(f"http://127.0.0.1:{args.port}/lab/tree/notebooks/{args.notebook}")
            page.wait_for_selector(".jp-Notebook", timeout=60_000)
            time.sleep(3)
            page.click(".jp-Cell >> nth=0")  # without a click Run All sometimes does nothing
            page.click("text=Run", timeout=10_000)
            page.click("text=Run All Cells", timeout=10_000)
            time.sleep(5)
            page.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle']",
                                   timeout=300_000)
            time.sleep(4)
            canvases = page.locator(".jupyter-matplotlib-canvas-div canvas")
            errors = page.locator(
                ".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr']")
            print(f"ipympl canvases: {canvases.count()}, stderr outputs: {errors.count()}")
            figure = page.locator(".jupyter-matplotlib-figure").first
            figure.scroll_into_view_if_needed()
            time.sleep(1)
            figure.screenshot(path=str(out / "figure-before.png"))
            if args.drag:
                box = canvases.nth(1).bounding_box()  # the top canvas takes the mouse
                fx, fy, tx, ty = args.drag
                x0, y0 = box["x"] + fx * box["width"], box["y"] + fy * box["height"]
                x1, y1 = box["x"] + tx * box["width"], box["y"] + ty * box["height"]
                page.mouse.move(x0, y0)
                page.mouse.down()
                for i in range(1, 21):
                    page.mouse.move(x0 + (x1 - x0) * i / 20, y0 + (y1 - y0) * i / 20)
                    time.sleep(0.06)
                page.mouse.up()
                time.sleep(6)
                figure.screenshot(path=str(out / "figure-after.png"))
            page.screenshot(path=str(out / "page.png"))
            browser.close()
    finally:
        server.terminate()
        server.wait(10)
        shutil.rmtree(work, ignore_errors=True)
    print(f"screenshots in {out}/")


if __name__ == "__main__":
    main()
