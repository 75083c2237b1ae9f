"""The replay as a user meets it: opened in a real browser (headless Chromium).

Skipped only when no Chromium is installed (Debian: ``apt-get install chromium``).
The browser runs with its network pointed at a closed port, so a page that
needed anything from the network would not draw.
"""
import re

import numpy as np
import pytest

from ev3bike.physics import load_params
from ev3bike.testing.browser import BROWSER, chromium as browser_run
from ev3bike.view import PredictionOverlay, motion_from_ride, read_ride, render_html

PIL = pytest.importorskip("PIL.Image")

pytestmark = [pytest.mark.skipif(BROWSER is None, reason="no chromium on PATH (apt-get install chromium)"),
              pytest.mark.slow]

WIDTH, HEIGHT = 1280, 800
# the 3D view: left 3/5 of the window between the 36 px header and the 44 px footer
VIEW = (8, 44, int(WIDTH * 0.6) - 8, HEIGHT - 52)


def chromium(tmp_path, *args):
    return browser_run(tmp_path, *args, width=WIDTH, height=HEIGHT)


def screenshot(tmp_path, page, fragment, name):
    png = tmp_path / name
    chromium(tmp_path, "--screenshot=%s" % png, "file://%s#%s" % (page, fragment))
    assert png.exists(), "chromium wrote no screenshot"
    return np.asarray(PIL.open(png).convert("RGB")).astype(int)


def status(tmp_path, page, fragment):
    """The page's status element after its script ran: what it shows at that time."""
    out = chromium(tmp_path, "--dump-dom", "--virtual-time-budget=2000", "file://%s#%s" % (page, fragment)).stdout
    tag = re.search(r"<output id=\"status\"([^>]*)>", out)
    assert tag, "no status element in the page:\n" + out[-2000:]
    return dict(re.findall(r'data-([\w-]+)="([^"]*)"', tag.group(1)))


def bike_mask(img):
    """Pixels of the 3D view that are the bike: its greys and blacks (and the red kickstand).

    Sky, ground, grid, path and shadow are all tinted (blue or green); the bike's
    LEGO greys are not, so "untinted" finds it without knowing where it is.
    """
    x0, y0, x1, y1 = VIEW
    view = img[y0:y1, x0:x1]
    spread = view.max(axis=2) - view.min(axis=2)
    red = (view[:, :, 0] > 150) & (view[:, :, 1] < 90) & (view[:, :, 2] < 90)
    return (spread <= 14) | red


@pytest.fixture(scope="module")
def page(real_ride_log, tmp_path_factory):
    return render_html(real_ride_log, "lego", str(tmp_path_factory.mktemp("html") / "ride.html"))


def test_the_bike_is_drawn_and_moves(page, tmp_path):
    # a ride of the simulated bike (python3 -m ev3bike --once): calibrating at 1 s, riding at 6 s
    early = screenshot(tmp_path, page, "t=1&clean", "early.png")
    late = screenshot(tmp_path, page, "t=6&clean", "late.png")
    m_early, m_late = bike_mask(early), bike_mask(late)
    assert m_early.sum() > 3000 and m_late.sum() > 3000, "bike not visible in the 3D view"
    # the bike itself changed: its pixels are not where they were (lean, steer, wheels, kickstand)
    assert (m_early ^ m_late).sum() > 1000
    # and it went somewhere: the ground grid passed by as the camera followed ...
    x0, y0, x1, y1 = VIEW
    diff = np.abs(early[y0:y1, x0:x1] - late[y0:y1, x0:x1]).sum(axis=2) > 30
    assert diff.mean() > 0.05
    # ... and the path behind it is drawn (the travelled part, solid blue #2463c9)
    def path_pixels(img):
        v = img[y0:y1, x0:x1]
        return ((np.abs(v - np.array([36, 99, 201])).max(axis=2) < 40)).sum()
    assert path_pixels(late) > path_pixels(early) + 300


def test_seen_by_a_camera_that_stays_put_the_bike_goes_where_the_path_goes(page, real_ride_log, tmp_path):
    # a camera high above the middle of the path (&follow=0, elevation 1.45 rad)
    shots = [screenshot(tmp_path, page, "t=%g&clean&follow=0&el=1.45" % t, "fixed%g.png" % t) for t in (1.0, 8.0)]
    masks = [bike_mask(img) for img in shots]
    assert all(m.sum() > 150 for m in masks), [int(m.sum()) for m in masks]
    centres = [np.array([np.nonzero(m)[1].mean(), np.nonzero(m)[0].mean()]) for m in masks]
    motion = motion_from_ride(read_ride(real_ride_log), load_params("lego"))
    ground = np.hypot(*(np.interp(8.0, motion.t, v) - np.interp(1.0, motion.t, v) for v in (motion.x, motion.y)))
    assert ground > 1.0                                   # the simulated ride went somewhere ...
    assert np.linalg.norm(centres[1] - centres[0]) > 80   # ... and so did the bike on the screen


def test_the_page_seeks_to_the_time_asked_and_shows_the_logged_state(page, real_ride_log, tmp_path):
    ride = read_ride(real_ride_log)
    motion = motion_from_ride(ride, load_params("lego"))
    seen = set()
    for t in (1.0, 6.0, motion.t[-1] - 0.05):
        st = status(tmp_path, page, "t=%g" % t)
        assert "error" not in st, st.get("error")
        assert float(st["t"]) == pytest.approx(t, abs=1e-3)
        i = int(np.searchsorted(motion.t, t))
        assert st["phase"] == ride.phase[i]
        assert st["kick"] == ("up" if ride.columns["kick_up"][i] else "down")
        assert float(st["x"]) == pytest.approx(motion.x[i], abs=5e-3)
        assert float(st["y"]) == pytest.approx(motion.y[i], abs=5e-3)
        assert st["reason"] == ride.stop_reason
        seen.add(st["phase"])
    assert seen == {"calibrate", "run", "stop"}


def test_benchmark_bicycle_and_overlay_draw(ride_log, tmp_path):
    bench = render_html(ride_log, "benchmark", str(tmp_path / "bench.html"))
    assert bike_mask(screenshot(tmp_path, bench, "t=3&clean", "bench.png")).sum() > 3000
    ride = read_ride(ride_log)
    pred = PredictionOverlay(ride.t_s, -ride.columns["theta_urad"] * 1e-6, ride.columns["delta_urad"] * 1e-6, label="model")
    ghost = render_html(ride, "lego", str(tmp_path / "ghost.html"), overlay=pred, overlay_mode="side")
    img = screenshot(tmp_path, ghost, "t=3&clean", "ghost.png")
    x0, y0, x1, y1 = VIEW
    view = img[y0:y1, x0:x1]
    r, g, b = (view[:, :, k].astype(float) + 1 for k in range(3))
    # the model's bike is tinted orange: its light grey brick becomes a sand colour that
    # neither the measured bike, the ground nor the orange path (g/r 0.58) has
    sand = (r > 100) & (g / r > 0.66) & (g / r < 0.85) & (b / r < 0.6)
    assert sand.sum() > 1500, "the model's bike (orange) is not drawn"
    assert bike_mask(img).sum() > 3000


def test_the_labs_prediction_rides_on_the_measured_bike(real_ride_log, tmp_path):
    # ev3bike view LOG --prediction lego --horizon 25: the lab's 25-step steer as an orange ghost
    from ev3bike.cli import main
    page = str(tmp_path / "pred.html")
    assert main(["view", real_ride_log, "--prediction", "lego", "--horizon", "25", "--out", page]) == 0
    st = status(tmp_path, page, "t=5")
    assert "error" not in st, st.get("error")
    img = screenshot(tmp_path, page, "t=5&clean", "pred.png")
    x0, y0, x1, y1 = VIEW
    view = img[y0:y1, x0:x1]
    r, g, b = (view[:, :, k].astype(float) + 1 for k in range(3))
    sand = (r > 100) & (g / r > 0.66) & (g / r < 0.85) & (b / r < 0.6)
    assert sand.sum() > 1500, "the prediction's bike (orange) is not drawn"
    plain = screenshot(tmp_path, render_html(real_ride_log, "lego", str(tmp_path / "plain.html")), "t=5&clean", "p.png")
    pv = plain[y0:y1, x0:x1]
    r, g, b = (pv[:, :, k].astype(float) + 1 for k in range(3))
    assert ((r > 100) & (g / r > 0.66) & (g / r < 0.85) & (b / r < 0.6)).sum() < sand.sum() / 5


def test_the_hud_words_the_side_as_the_map_draws_it(ride_log, tmp_path):
    # "0.12 m left", never "-0.12 m right"; the heading within -180..180 degrees
    page = render_html(ride_log, "lego", str(tmp_path / "hud.html"))
    ride = read_ride(ride_log)
    motion = motion_from_ride(ride, load_params("lego"))
    for t in (2.0, 7.5):
        dom = chromium(tmp_path, "--dump-dom", "--virtual-time-budget=2000", "file://%s#t=%g" % (page, t)).stdout
        m = re.search(r"path: (-?[\d.]+) m ahead, (-?[\d.]+) m (right|left), heading (-?[\d.]+)", dom)
        assert m, dom[-2000:]
        y = float(np.interp(t, motion.t, motion.y))
        assert not m.group(2).startswith("-")
        assert m.group(3) == ("right" if y >= 0 else "left")
        assert float(m.group(2)) == pytest.approx(abs(y), abs=0.011)
        assert -180.0 <= float(m.group(4)) <= 180.0
