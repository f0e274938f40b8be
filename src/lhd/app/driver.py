"""Run `lhd app` in a subprocess and drive its page in headless chromium (Playwright): for the tests,
benchmarks/app_load.py and the screenshots in docs/. Needs the test extra (playwright) and a
chromium on PATH (Debian's `chromium`; Playwright's own download is not used).
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from contextlib import contextmanager
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def running_app(port: int | None = None, timeout: float = 180.0, log: str | Path | None = None):
    """Start `lhd app --port P` and yield (url, process) once it answers; stop it afterwards."""
    port = port or free_port()
    env = {**os.environ, "GRADIO_ANALYTICS_ENABLED": "False"}
    out = open(log, "w") if log else subprocess.DEVNULL
    proc = subprocess.Popen([sys.executable, "-m", "lhd.cli.main", "app", "--port", str(port)], env=env,
                            stdout=out, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/"
    try:
        t0 = time.monotonic()
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"lhd app exited with status {proc.returncode}")
            try:
                with urllib.request.urlopen(url, timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() - t0 > timeout:
                raise RuntimeError(f"lhd app did not answer on {url} within {timeout:.0f} s")
            time.sleep(0.5)
        yield url, proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        if log:
            out.close()


# Offline and quiet: no background connections (on a closed network they are refused or hang), no GPU,
# no first-run or sync work; the flags this machine's own browser check starts chromium with.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


@contextmanager
def browser():
    """A headless chromium (Debian's) driven by Playwright."""
    from playwright.sync_api import sync_playwright
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        raise RuntimeError("no chromium on PATH: apt-get install -y chromium")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


class Page:
    """The planning page in one browser tab: open, click robots, write instructions, plan."""

    def __init__(self, browser, url: str, width: int = 1300, height: int = 1500):
        self.page = browser.new_page(viewport={"width": width, "height": height}, accept_downloads=True)
        self.hosts: set[str] = set()                       # every host the page sent a request to
        self.page.on("request", lambda r: self.hosts.add(r.url.split("/")[2]))
        self.page.goto(url)
        self.wait_text("#message", "objects")

    def wait_text(self, selector: str, text: str, timeout: float = 60.0) -> None:
        self.page.wait_for_function(
            f"(document.querySelector({json.dumps(selector)}) || {{innerText: ''}}).innerText.includes({json.dumps(text)})",
            timeout=timeout * 1000)

    def text(self, selector: str) -> str:
        return self.page.locator(selector).inner_text()

    def click_picture(self, fx: float, fy: float) -> str:
        """Click at (fx, fy) of the picture's width and height (0..1, from the top left); wait for the
        robots line to change and return it."""
        before = self.text("#robots").strip()
        img = self.page.locator("#canvas img")
        # the picture is replaced when a scene loads: click only once it has loaded and stopped moving
        self.page.wait_for_function("(() => { const i = document.querySelector('#canvas img'); "
                                    "return i && i.complete && i.naturalWidth > 0; })()")
        box = img.bounding_box()
        for _ in range(20):
            time.sleep(0.05)
            again = img.bounding_box()
            if again == box:
                break
            box = again
        img.click(position={"x": box["width"] * fx, "y": box["height"] * fy})
        self.page.wait_for_function(
            "(() => { const t = document.querySelector('#robots').innerText.trim(); "
            f"return t != {json.dumps(before)} && /^(no robots|\\d+ robots?:)/.test(t); }})()")
        return self.text("#robots").strip()

    def instructions(self, lines: list[str]) -> None:
        self.page.locator("#instructions textarea").fill("\n".join(lines))

    def choose(self, selector: str, value: str) -> None:
        """Set a dropdown's value by typing it and pressing Enter."""
        box = self.page.locator(f"{selector} input")
        box.fill(value)
        box.press("Enter")

    def plan(self, timeout: float = 120.0) -> float:
        """Click Plan; wait for a new animation (its image source changes); return the seconds it took."""
        old = self.animation_src()
        t0 = time.perf_counter()
        self.page.locator("#plan").click()
        self.page.wait_for_function(
            "(() => { const i = document.querySelector('#animation img'); "
            f"return i && i.complete && i.naturalWidth > 0 && i.src != {json.dumps(old)}; }})()",
            timeout=timeout * 1000)
        return time.perf_counter() - t0

    def animation_src(self) -> str:
        img = self.page.locator("#animation img")
        return img.get_attribute("src") if img.count() else ""

    def wait_downloads(self, timeout: float = 60.0) -> None:
        self.page.wait_for_selector("#downloads a[download='plan.csv']", timeout=timeout * 1000)

    def download(self, name: str) -> Path:
        with self.page.expect_download() as d:
            self.page.locator(f"#downloads a[download='{name}']").click()
        return Path(d.value.path())

    def summary_rows(self) -> list[list[str]]:
        """The summary table's body rows, as cell texts."""
        rows = self.page.locator("#summary .virtual-row[role=row]")
        return [[c.strip() for c in rows.nth(i).locator("[role=gridcell]").all_inner_texts()]
                for i in range(rows.count())]
