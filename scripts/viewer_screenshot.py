"""Open a recording in the Rerun web viewer under headless Chromium and save a screenshot.

Outside the package and CI, which cannot install a browser; it checks by eye that a recording
opens in the viewer with the blueprint's layout (docs/recording.md shows its output). Needs
Debian's ``chromium`` and ``chromium-driver`` and ``pip install selenium``:

    python scripts/viewer_screenshot.py x.rrd --out docs/viewer_intersection.png

The viewer draws with Chromium's software rasterizer (``--renderer webgl``) and takes minutes
to take in a whole episode (the time series come last, at the recorder's close), hence
``--wait``.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

from selenium import webdriver
from selenium.webdriver.chrome.service import Service

CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)


def free_port() -> int:
    """A TCP port nobody listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout_s: float) -> None:
    """Return once something accepts connections on `port`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    sys.exit(f"error: the viewer did not listen on port {port} within {timeout_s:.0f} s")


def screenshot(recording: Path, out: Path, wait_s: float, size: tuple[int, int]) -> None:
    """Serve `recording` to the web viewer, open it in Chromium, save the page after `wait_s`."""
    web_port, grpc_port = free_port(), free_port()
    server = subprocess.Popen(
        [
            str(Path(sys.executable).with_name("rerun")),  # rerun-sdk's CLI, beside this Python
            "--serve-web",
            "--renderer",
            "webgl",
            "--web-viewer-port",
            str(web_port),
            "--port",
            str(grpc_port),
            str(recording),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # `rerun` starts the viewer binary as its child: stop both
    )
    try:
        wait_for_port(web_port, 30)
        source = quote(f"rerun+http://localhost:{grpc_port}/proxy", safe="")
        options = webdriver.ChromeOptions()
        options.binary_location = "/usr/bin/chromium"
        for flag in (*CHROMIUM_FLAGS, f"--window-size={size[0]},{size[1]}"):
            options.add_argument(flag)
        browser = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
        try:
            browser.get(f"http://127.0.0.1:{web_port}?url={source}&renderer=webgl")
            time.sleep(wait_s)
            out.parent.mkdir(parents=True, exist_ok=True)
            browser.save_screenshot(str(out))
        finally:
            browser.quit()
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path, help="the .rrd to open")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--wait", type=float, default=200.0, help="seconds to let it load")
    parser.add_argument("--size", type=int, nargs=2, default=(1600, 1000), metavar=("W", "H"))
    args = parser.parse_args()
    if not args.recording.is_file():
        parser.error(f"no recording {args.recording}")
    screenshot(args.recording, args.out, args.wait, tuple(args.size))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
