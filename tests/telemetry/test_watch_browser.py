"""``ev3bike watch``'s page as a user meets it: headless Chromium, while a simulated ride streams to it.

Real processes on loopback: the watch, ``python3 -m ev3bike --telemetry`` riding the simulated
bike until it is told to stop (no time limit, no obstacle), and Chromium loading the page twice
during the ride. Skipped only when no Chromium is installed (Debian: ``apt-get install chromium``).
``EV3BIKE_SCREENSHOT=docs/img/watch.png`` keeps the screenshot (how docs/img/watch.png was made).
"""
import os
import re
import shutil
import signal
import sys

import pytest

from ev3bike.testing.browser import BROWSER, chromium as browser_run

# a browser and a whole ride: a ride-level test (pyproject's `slow`), like tests/view/test_browser.py; under a
# load of 12-15 on two cores its screenshot can take more than the 90 s it is given
pytestmark = [pytest.mark.skipif(BROWSER is None, reason="no chromium on PATH (apt-get install chromium)"),
              pytest.mark.slow]

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def chromium(tmp_path, *args):
    # the watch's page on loopback (the closed-port proxy stays: loopback bypasses it); it polls a live
    # ride: more time than a file's 60 s
    return browser_run(tmp_path, *args, timeout_s=90)


def status(tmp_path, url):
    """The page's status element after 3 s of its polling: what it shows then."""
    out = chromium(tmp_path, "--dump-dom", "--virtual-time-budget=3000", url).stdout
    tag = re.search(r"<output id=\"status\"([^>]*)>", out)
    assert tag, "no status element in the page:\n" + out[-2000:]
    return dict(re.findall(r'data-([\w-]+)="([^"]*)"', tag.group(1)))


def test_the_page_draws_a_simulated_ride_while_it_runs(tmp_path, spawn):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    watch = spawn([sys.executable, "-m", "ev3bike.cli", "watch", "--brick", "none", "--listen-port", "0",
                   "--http-port", "0", "--no-browser", "--log-dir", str(tmp_path / "pc"), "--seconds", "300"],
                  env=env, cwd=str(tmp_path))
    first = watch.proc.stdout.readline()
    m = re.search(r"watching: (\S+)\s+\(UDP (\d+)", first)
    assert m, first
    url, port = m.group(1), int(m.group(2))
    ride = spawn([sys.executable, "-m", "ev3bike", "--once", "--backend", "fake", "--seed", "2",
                  "--time-limit", "none", "--obstacle-m", "none", "--telemetry", "127.0.0.1:%d" % port,
                  "--log-dir", str(tmp_path / "brick")], env=env, cwd=str(tmp_path))

    def copy_rows():
        names = os.listdir(str(tmp_path / "pc")) if (tmp_path / "pc").exists() else []
        if not names:
            return 0
        with open(str(tmp_path / "pc" / names[0])) as f:
            return sum(1 for line in f if line[:1].isdigit())
    ride.wait_until(lambda: copy_rows() > 1500, timeout_s=180, what="the ride past lift-off in the copy")
    early = status(tmp_path, url)
    assert early["ride"].startswith("ride-") and early["live"] == "true"
    assert early["phase"] == "run" and early["reason"] == ""
    assert int(early["rows"]) > 1500 and int(early["drawn"]) > 1000        # lines on the charts
    shot = tmp_path / "watch.png"
    chromium(tmp_path, "--screenshot=%s" % shot, "--virtual-time-budget=3000", url)
    later = status(tmp_path, url)
    assert later["ride"] == early["ride"] and int(later["last-tick"]) > int(early["last-tick"])   # it moves
    assert ride.proc.poll() is None, "the ride ended before the page was seen"
    # now stop the ride (as Ctrl-C would): the page shows the stop reason
    ride.signal(signal.SIGINT)
    rstatus, out, err = ride.finish(timeout_s=60)
    assert rstatus == 130, out + err
    ended = status(tmp_path, url)
    assert ended["live"] == "false" and ended["reason"] == "SIGINT"
    Image = pytest.importorskip("PIL.Image")      # Pillow comes with matplotlib; it is no dependency of ours
    img = Image.open(str(shot)).convert("RGB")
    assert img.size == (1280, 800)
    # the lean chart's line (#2463c9) is drawn in its panel
    blue = sum(1 for x in range(60, 980, 2) for y in range(60, 210, 2)
               if img.getpixel((x, y)) == (0x24, 0x63, 0xc9))
    assert blue > 50
    keep = os.environ.get("EV3BIKE_SCREENSHOT")
    if keep:
        shutil.copy(str(shot), os.path.join(REPO, keep))
