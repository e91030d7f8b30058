"""Screenshots of a leaderboard web page in headless Chromium: its top (the summary and the first track's opening)
and one track's section, as ``docs/leaderboard_page.png`` and ``docs/leaderboard_page_track.png``::

    python -m swarm_env.evaluation.html leaderboard/v1-quick/leaderboard.json site/v1-quick
    python -m studies.page_screenshots site/v1-quick/index.html --track scale --out docs/leaderboard_page
"""

from __future__ import annotations

import argparse
import base64
import tempfile
import time
from pathlib import Path

from swarm_env.io import atomic_write_bytes
from tests.devtools import open_chromium

WIDTH, TOP_HEIGHT = 1400, 1500
"""Window width and the height of the top screenshot, pixels."""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("index", help="the page's index.html")
    p.add_argument("--track", default=None, help="the track whose section is shot (default: the first)")
    p.add_argument("--out", default="docs/leaderboard_page", help="prefix of the two PNG files")
    args = p.parse_args(argv)
    index = Path(args.index).resolve()
    with tempfile.TemporaryDirectory() as profile, open_chromium(profile, WIDTH, TOP_HEIGHT) as tools:
        tools.open(index.as_uri())
        tools.evaluate("Array.from(document.images).map(i => (i.loading = 'eager', 0))")
        time.sleep(1.0)
        top = tools.call("Page.captureScreenshot", format="png",
                         clip={"x": 0, "y": 0, "width": WIDTH, "height": TOP_HEIGHT, "scale": 1})
        selector = f"#track-{args.track}" if args.track else "section"
        box = tools.evaluate(f"(function () {{ var r = document.querySelector('{selector}').getBoundingClientRect(); "
                             "return [r.left + window.scrollX, r.top + window.scrollY, r.width, r.height]; })()")
        x, y, w, h = box
        track = tools.call("Page.captureScreenshot", format="png", captureBeyondViewport=True,
                           clip={"x": 0, "y": y - 8, "width": WIDTH, "height": min(h + 16, 3200), "scale": 1})
    for suffix, shot in (("", top), ("_track", track)):
        path = Path(f"{args.out}{suffix}.png")
        atomic_write_bytes(path, base64.b64decode(shot["data"]))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
