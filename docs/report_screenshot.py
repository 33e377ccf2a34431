"""Render a run's report.html in a headless browser and save a screenshot (PNG), to see the page
as a colleague's browser shows it.

    python docs/report_screenshot.py data/runs/<run>/report.html [out.png]

Uses Playwright's Chromium when installed (pip install playwright; playwright install
chromium), else a Chrome or Chromium found on the PATH (--headless --screenshot).  Exits 2,
saying so, when neither is there.
"""
import shutil
import subprocess
import sys
from pathlib import Path


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    page = Path(sys.argv[1]).resolve()
    out = Path(sys.argv[2] if len(sys.argv) > 2 else page.with_suffix(".png")).resolve()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    if sync_playwright is not None:
        with sync_playwright() as p:
            browser = p.chromium.launch()
            tab = browser.new_page(viewport={"width": 1200, "height": 900})
            tab.goto(page.as_uri())
            tab.screenshot(path=str(out), full_page=True)
            browser.close()
        print(out)
        return 0
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        exe = shutil.which(name)
        if exe:
            subprocess.run([exe, "--headless", "--disable-gpu", f"--screenshot={out}",
                            "--window-size=1200,3000", page.as_uri()], check=True)
            print(out)
            return 0
    print("no headless browser here: pip install playwright && playwright install chromium",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
