"""Make docs/report_first_screen.png: the first screen of the default sweep's report in headless Chromium.

Run ``make screenshot`` (it runs ``make demo`` first when the report is missing), so the README's
picture is always of what the current code writes. Needs Chromium (``apt-get install chromium``).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "reports" / "default" / "index.html"
OUT = ROOT / "docs" / "report_first_screen.png"
WINDOW = (1280, 900)


def main() -> int:
    names = ("chromium", "chromium-browser", "google-chrome")
    browser = next((shutil.which(n) for n in names if shutil.which(n)), None)
    if browser is None:
        print("error: screenshot: Chromium is not installed (apt-get install chromium)", file=sys.stderr)
        return 2
    if not REPORT.is_file():
        print(f"error: screenshot: {REPORT} is missing: run `make demo` first", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as profile:
        flags = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--hide-scrollbars",
                 f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}"]  # fmt: skip
        subprocess.run([browser, *flags, f"--screenshot={OUT}", REPORT.as_uri()], capture_output=True, timeout=120,
                       check=True)  # fmt: skip
    print(OUT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
