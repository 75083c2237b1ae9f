"""How big and how fast the replay of a long ride is (run on demand, not a test).

    python -m ev3bike.view.benchmark [LOG]

Without LOG it first rides the simulated bike for 10 minutes through the real
runtime (``python3 -m ev3bike --once --backend fake --time-limit 600
--obstacle-m none``, about 1-2 minutes). It reports the log's size, the time to
build the page (read, kinematics, scene, encode, write; best of 3), the
page's size, and, when Chromium is installed, the page's start-up and its cost
per drawn frame in a headless browser (software canvas, no GPU), measured by
the page itself (``#bench=200``).
"""
import glob
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

from .page import render_html


def ten_minute_log(log_dir):
    subprocess.run([sys.executable, "-m", "ev3bike", "--once", "--backend", "fake", "--seed", "1",
                    "--time-limit", "600", "--obstacle-m", "none", "--log-dir", log_dir],
                   check=True, capture_output=True)
    return sorted(glob.glob(os.path.join(log_dir, "ride-*.csv")))[-1]


def browser_figures(page, work):
    browser = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
    if browser is None:
        return None
    out = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                          "--disable-component-update", "--disable-sync", "--no-first-run",
                          "--user-data-dir=%s" % os.path.join(work, "profile"), "--window-size=1280,800",
                          "--virtual-time-budget=60000", "--dump-dom", "file://%s#bench=200" % page],
                         capture_output=True, text=True, timeout=300).stdout
    tag = re.search(r'<output id="status"([^>]*)>', out)
    return dict(re.findall(r'data-([\w-]+)="([^"]*)"', tag.group(1))) if tag else {}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    work = tempfile.mkdtemp(prefix="ev3bike-view-bench-")
    if argv:
        log = argv[0]
    else:
        start = time.perf_counter()
        log = ten_minute_log(work)
        print("10-minute simulated ride written in %.1f s" % (time.perf_counter() - start))
    page = os.path.join(work, "ride.html")
    times = []
    for _ in range(3):
        start = time.perf_counter()
        render_html(log, "lego", page)
        times.append(time.perf_counter() - start)
    rows = sum(1 for line in open(log) if line[:1].isdigit())
    print("log: %s, %d rows, %.2f MB" % (log, rows, os.path.getsize(log) / 1e6))
    print("page: %.2f MB, built in %.2f s (best of 3; %s)" % (os.path.getsize(page) / 1e6, min(times),
                                                            ", ".join("%.2f" % t for t in times)))
    figures = browser_figures(page, work)
    if figures is None:
        print("browser: no chromium, not measured")
    else:
        print("browser (headless chromium, software canvas): start-up %s ms, %s ms per frame (%s)"
              % (figures.get("startup-ms"), figures.get("frame-ms"),
                 "error: " + figures["error"] if "error" in figures else "no script error"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
