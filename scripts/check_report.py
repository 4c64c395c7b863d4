#!/usr/bin/env python3
"""Check in headless Chromium that every image of a formation report renders.

Usage::

    python scripts/check_report.py RUN_DIR/report.html [--expect N] [--chromium PATH] [--screenshot OUT.png]

How: the report is copied into a fresh temporary directory with one small
script appended that, on the page's ``load`` event (fired only once every
image has loaded or failed), writes each ``<img>``'s ``complete`` flag and
``naturalWidth`` / ``naturalHeight`` into attributes. Chromium runs it with
``--dump-dom`` (the DOM after scripts ran; ``--virtual-time-budget`` lets the
load event fire before the dump) in a new empty profile, and this script
parses the dumped DOM: every image must be complete with a non-zero natural
size, there must be as many as the report's source holds (and ``--expect``,
if given), and the marker the script sets must be there (so "no images
found" cannot pass as "all images fine"). A broken data URI gives
``naturalWidth`` 0 and fails the check. ``--screenshot`` also saves what
Chromium drew, for a human look.

Exit code 0 when every image rendered, 1 otherwise; one line per image.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path

PROBE = """
<script>
window.addEventListener("load", function () {
  var images = document.images;
  for (var i = 0; i < images.length; i++) {
    images[i].setAttribute("data-complete", images[i].complete ? "1" : "0");
    images[i].setAttribute("data-natural-width", String(images[i].naturalWidth));
    images[i].setAttribute("data-natural-height", String(images[i].naturalHeight));
  }
  document.body.setAttribute("data-probe", String(images.length));
});
</script>
"""

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--virtual-time-budget=10000"]


class Images(HTMLParser):
    """Collects every ``<img>``'s attributes and the body's probe marker."""

    def __init__(self):
        super().__init__()
        self.images: list[dict] = []
        self.probe: str | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs))
        elif tag == "body":
            self.probe = dict(attrs).get("data-probe")


def find_chromium(explicit: str | None) -> str:
    for name in ([explicit] if explicit else ["chromium", "chromium-browser", "google-chrome"]):
        path = shutil.which(name) if name else None
        if path:
            return path
    sys.exit("check_report: chromium not found (Debian: apt-get install -y chromium)")


def run_chromium(chromium: str, page: Path, profile: Path, extra: list[str]) -> subprocess.CompletedProcess:
    command = [chromium, *FLAGS, f"--user-data-dir={profile}", *extra, page.as_uri()]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)


def check(report: Path, expect: int | None, chromium: str, screenshot: Path | None) -> int:
    source = report.read_text(encoding="utf-8")
    in_source = Images()
    in_source.feed(source)
    with tempfile.TemporaryDirectory(prefix="check-report-") as work:
        work = Path(work)
        page = work / "report.html"
        page.write_text(source.replace("</body>", PROBE + "</body>"), encoding="utf-8")
        done = run_chromium(chromium, page, work / "profile-dom", ["--dump-dom"])
        if done.returncode != 0 or "<body" not in done.stdout:
            print(f"FAIL chromium exited {done.returncode}: {done.stderr.strip()[-500:]}")
            return 1
        if screenshot is not None:
            shot = run_chromium(chromium, page, work / "profile-shot",
                                [f"--screenshot={screenshot.resolve()}", "--window-size=1200,2400"])
            print(f"screenshot {screenshot}: {'written' if screenshot.exists() else shot.stderr.strip()[-300:]}")
    dom = Images()
    dom.feed(done.stdout)
    failures = 0
    if dom.probe is None:
        print("FAIL the probe script did not run (no data-probe on <body>)")
        return 1
    for image in dom.images:
        name = image.get("data-file") or image.get("alt") or "?"
        width = int(image.get("data-natural-width", "0"))
        height = int(image.get("data-natural-height", "0"))
        fine = image.get("data-complete") == "1" and width > 0 and height > 0
        failures += not fine
        print(f"{'ok  ' if fine else 'FAIL'} {name}: {width} x {height} px")
    counts = {"in the report's source": len(in_source.images), "in Chromium's DOM": len(dom.images),
              "seen by the probe": int(dom.probe)}
    if expect is not None:
        counts["expected"] = expect
    if len(set(counts.values())) != 1 or not dom.images:
        print("FAIL image counts differ or are zero: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
        return 1
    print(f"{'FAIL' if failures else 'PASS'} {len(dom.images) - failures} of {len(dom.images)} images "
          f"rendered in {Path(chromium).name}")
    return 1 if failures else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", type=Path)
    parser.add_argument("--expect", type=int, default=None, help="number of images the page must hold")
    parser.add_argument("--chromium", default=None, help="the browser's executable")
    parser.add_argument("--screenshot", type=Path, default=None, help="also save a screenshot here")
    args = parser.parse_args()
    return check(args.report, args.expect, find_chromium(args.chromium), args.screenshot)


if __name__ == "__main__":
    sys.exit(main())
