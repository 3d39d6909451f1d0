"""Retake the README's pictures of the catalogue: docs/img/site-index.png and docs/img/site-dataset.png.

    python scripts/site_screenshots.py [--dataset distillhub/cartpole-2d-k3] [--chromium /usr/bin/chromium]

Builds the site as a fresh clone would (the index, eval/results, an empty cache), serves it on a free loopback
port and photographs the top of the index and of one dataset's page in headless Chromium (Debian's ``chromium``,
driven by Playwright, as tests/test_site_browser.py does).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="distillhub/cartpole-2d-k3", help="the dataset page to photograph")
    ap.add_argument("--chromium", default="/usr/bin/chromium", help="the Chromium to drive (default: Debian's)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img", help="where the PNGs go (default: docs/img)")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="site-shots-") as tmp:
        os.environ["DISTILLHUB_CACHE"] = str(Path(tmp) / "cache")  # nothing cached: what a fresh clone shows
        from distillhub.site import build_site, site_server

        report = build_site(Path(tmp) / "site", results=ROOT / "eval" / "results")
        server = site_server(report.out, port=0, log=False)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        base = f"http://127.0.0.1:{server.server_address[1]}/"
        args.out.mkdir(parents=True, exist_ok=True)
        try:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=args.chromium, args=["--no-sandbox"])
                page = browser.new_page(viewport={"width": 1600, "height": 900})
                page.goto(base + "index.html", wait_until="load")
                page.screenshot(path=str(args.out / "site-index.png"))
                page.set_viewport_size({"width": 1280, "height": 1060})
                page.goto(base + f"datasets/{args.dataset}.html", wait_until="load")
                page.screenshot(path=str(args.out / "site-dataset.png"))
                browser.close()
        finally:
            server.shutdown()
            server.server_close()
    for name in ("site-index.png", "site-dataset.png"):
        print(f"wrote {args.out / name} ({(args.out / name).stat().st_size:,} bytes)")


if __name__ == "__main__":
    main()
