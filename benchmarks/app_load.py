"""The planning page under use: latency in the browser, load from concurrent clients, bad uploads.

Starts `lhd app` on a free port of 127.0.0.1 (bounded: every step has a time limit) and measures
1. latency: in headless chromium, 9 robots clicked on room variant 3 with 9 instructions (benchmark
   case 0's), then Plan clicked 10 times (seeds 0..9): seconds from the click to the new animation
   loaded in the page; median (target <= 1 s);
2. load: 40 plan requests (9 robots each, benchmark cases 0..39) from 4 concurrent clients through
   the page's own API (gradio_client, endpoint /plan_scene: the Plan button's planning); every answer
   checked (9 rows, the instructions sent); the app's resident memory before and after (target:
   growth < 200 MB);
3. bad uploads through the picture upload (endpoint /load_picture): a file that is not an image, a
   50 MB file and a 20000 x 20000 PNG (decompression bomb): each must be refused with a message (or,
   for the 50 MB file, by the server's upload limit) and the app must plan afterwards.
Prints a markdown table and writes it to docs/benchmarks/app_load.md; `--screenshots DIR` also
writes DIR/app-before.png and DIR/app-after.png (the page before and after planning).

    python benchmarks/app_load.py [--screenshots docs]
"""
from __future__ import annotations

import argparse
import os
import statistics
import struct
import sys
import tempfile
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit_table  # noqa: E402

import numpy as np  # noqa: E402

from lhd.app.driver import Page, browser, running_app  # noqa: E402
from lhd.planning.problems import sample_case  # noqa: E402

FAMILY, VARIANT, ROBOTS = "room", 3, 9


def rss_mb(pid: int) -> float:
    """Resident memory of a process (MB), from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def case(k: int) -> tuple[np.ndarray, list[str]]:
    """(starts (9, 2) units, 9 instructions) for case k on the page's room variant 3: the starts of
    benchmark case k (its free space is the page scene's), one instruction per object of the scene."""
    from lhd.app.service import benchmark
    from lhd.scenes.instructions import instruction
    kinds = benchmark(FAMILY, VARIANT).kinds
    rng = np.random.default_rng(k)
    order = rng.permutation(len(kinds))[:ROBOTS]
    return sample_case(FAMILY, VARIANT, ROBOTS, k).starts, [instruction(kinds[i], rng) for i in order]


def latency(b, url: str, plans: int, shots: Path | None) -> list[float]:
    page = Page(b, url)
    starts, lines = case(0)
    for x, y in starts:                                       # the square [-1, 1]^2, y up; the picture's y down
        page.click_picture((x + 1) / 2, (1 - y) / 2)
    page.instructions(lines)
    if shots:
        page.page.screenshot(path=str(shots / "app-before.png"), full_page=True)
    times = []
    for seed in range(plans):
        page.page.locator("#seed input").fill(str(seed))
        times.append(page.plan())
        page.wait_downloads()
    if shots:
        time.sleep(1.0)                                       # the score field drawn after the plan
        page.page.screenshot(path=str(shots / "app-after.png"), full_page=True)
    return times


def one_plan(url: str, k: int) -> tuple[bool, float]:
    from gradio_client import Client
    client = Client(url, verbose=False, analytics_enabled=False)
    starts, lines = case(k)
    t0 = time.perf_counter()
    path, rows, message = client.predict(FAMILY, str(VARIANT), "default", ";".join(f"{x:.4f},{y:.4f}" for x, y in starts),
                                         "\n".join(lines), "learned", "1", str(k), api_name="/plan_scene")
    dt = time.perf_counter() - t0
    data = rows["data"] if isinstance(rows, dict) else rows
    ok = not message and len(data) == ROBOTS and [r[1] for r in data] == lines and Path(path).name == "plan.json"
    return ok, dt


def load(url: str, requests: int, clients: int) -> tuple[int, list[float]]:
    per = requests // clients

    def client_run(c: int):
        return [one_plan(url, c * per + i) for i in range(per)]
    with ThreadPoolExecutor(clients) as pool:
        results = [r for rs in pool.map(client_run, range(clients)) for r in rs]
    return sum(ok for ok, _ in results), [dt for _, dt in results]


def bomb_png(path: Path, side: int) -> Path:
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", side, side, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))
    return path


def bad_uploads(url: str, tmp: Path) -> list[tuple[str, str]]:
    """(what, how it was refused) for each bad upload: the 50 MB file posted to gradio's upload route
    (the server's limit, MAX_UPLOAD_BYTES), the others through the page's upload handler."""
    from gradio_client import Client, handle_file
    (tmp / "notes.png").write_text("this is not an image")
    big = tmp / "big.png"
    with open(big, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.truncate(50 * 2 ** 20)
    import httpx
    with open(big, "rb") as f:                                   # past the client: straight to the server
        r = httpx.post(f"{url}gradio_api/upload", files={"files": ("big.png", f, "image/png")}, timeout=60)
    out = [("50 MB file (posted to the upload route)",
            f"HTTP {r.status_code}: {r.text[:100]}" if r.status_code >= 400 else f"ACCEPTED: HTTP {r.status_code}")]
    files = [("not an image", tmp / "notes.png"), ("20000 x 20000 PNG", bomb_png(tmp / "bomb.png", 20000))]
    for what, path in files:
        client = Client(url, verbose=False, analytics_enabled=False)
        try:
            res = client.predict(handle_file(str(path)), None, api_name="/load_picture")
            message = res[-1] if isinstance(res, (list, tuple)) else str(res)
            out.append((what, message.replace("**Problem:** ", "") if "Problem" in message else f"ACCEPTED: {message}"))
        except Exception as e:                                   # noqa: BLE001  the server's own refusal
            out.append((what, f"refused by the server: {str(e).splitlines()[0][:120]}"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=int, default=10)
    ap.add_argument("--requests", type=int, default=40)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--screenshots", help="directory for app-before.png and app-after.png")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs" / "benchmarks" / "app_load.md"))
    args = ap.parse_args()
    shots = Path(args.screenshots) if args.screenshots else None
    with tempfile.TemporaryDirectory() as tmp, running_app(log=Path(tmp) / "app.log") as (url, proc):
        with browser() as b:
            times = latency(b, url, args.plans, shots)
        one_plan(url, 0)
        rss0 = rss_mb(proc.pid)
        t0 = time.perf_counter()
        answered, req_times = load(url, args.requests, args.clients)
        wall = time.perf_counter() - t0
        rss1 = rss_mb(proc.pid)
        refusals = bad_uploads(url, Path(tmp))
        still, _ = one_plan(url, 41)
        serving = still and proc.poll() is None
    load_avg = os.getloadavg()[0]
    lines = [f"`lhd app` under use ({os.cpu_count()} CPU cores, load average {load_avg:.1f} at the end; "
             f"{ROBOTS} robots on {FAMILY} variant {VARIANT}, learned field). "
             "Command: `python benchmarks/app_load.py`.", "",
             "| measure | result | target |", "|---|---|---|",
             f"| click on Plan -> animation shown, median of {len(times)} plans | {statistics.median(times):.2f} s "
             f"(min {min(times):.2f}, max {max(times):.2f}) | <= 1 s |",
             f"| {args.requests} plan requests, {args.clients} concurrent clients: answered correctly | "
             f"{answered}/{args.requests} in {wall:.1f} s (per request median {statistics.median(req_times):.2f} s, "
             f"max {max(req_times):.2f} s) | all |",
             f"| the app's memory before -> after the {args.requests} requests | {rss0:.0f} -> {rss1:.0f} MB "
             f"({rss1 - rss0:+.0f} MB) | growth < 200 MB |"]
    lines += [f"| bad upload: {what} | {how} | refused with a message |" for what, how in refusals]
    lines.append(f"| the app plans after the bad uploads | {'yes' if serving else 'NO'} | yes |")
    emit_table(lines, Path(args.out))


if __name__ == "__main__":
    main()
