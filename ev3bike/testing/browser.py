"""Headless Chromium for the tests that look at a page as a user sees it (the replay, the lab report).

``BROWSER`` is None when no Chromium is installed (Debian: ``apt-get install chromium``); tests
then skip. The browser runs with its network pointed at a closed port, so a page that needed
anything from the network would not draw.
"""
import shutil
import subprocess

BROWSER = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)


def chromium(tmp_path, *args, width=1280, height=800, timeout_s=60):
    """Run the browser headless with ``args`` (e.g. ``--screenshot=PNG``, ``--dump-dom``, then a URL).

    A page served on loopback (``ev3bike watch``'s) still loads behind the closed-port proxy:
    Chromium never sends loopback requests through a proxy.
    """
    cmd = [BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
           "--proxy-server=127.0.0.1:9", "--user-data-dir=%s" % (tmp_path / "profile"),
           "--window-size=%d,%d" % (width, height)] + list(args)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
