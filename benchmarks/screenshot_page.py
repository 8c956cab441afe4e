"""Screenshot a web page with headless Chromium once it has rendered: `python screenshot_page.py URL OUT.png`.

Chromium is driven over its DevTools pipe (``--remote-debugging-pipe``: JSON messages on fds 3 and 4,
so no extra package is needed), with software WebGL (``--use-angle=swiftshader``) for a machine
without a GPU. The page counts as rendered when its loading text is gone; then the script waits
``--settle`` seconds for the data to arrive and be drawn, takes the picture, scales it to
``--width`` pixels and stops the browser it started.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any

import cv2
import numpy as np


class DevTools:
    """One Chromium over its DevTools pipe."""

    def __init__(self, chromium: str, width: int, height: int, profile: str) -> None:
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def give_pipes() -> None:  # in the child: the protocol wants them as fds 3 (its input) and 4 (its output)
            a, b = os.dup(to_browser_r), os.dup(from_browser_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.process = subprocess.Popen(
            [chromium, "--headless=new", "--no-sandbox", "--remote-debugging-pipe", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--hide-scrollbars", "--no-first-run", f"--user-data-dir={profile}",
             f"--window-size={width},{height}", "about:blank"],
            pass_fds=(to_browser_r, from_browser_w, 3, 4), preexec_fn=give_pipes,  # 3, 4: kept after the dup2
            start_new_session=True,  # its renderer and GPU processes share its group, stopped with it
            stdout=subprocess.DEVNULL, stderr=None if os.environ.get("SCREENSHOT_DEBUG") else subprocess.DEVNULL,
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._next_id = 0
        self._buffer = b""

    def call(self, method: str, session: str | None = None, **params: Any) -> dict:
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        while True:
            reply = self._read()
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def _read(self) -> dict:
        while b"\0" not in self._buffer:
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed its DevTools pipe (did it start? is it Debian's chromium?)")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def close(self) -> None:
        group = self.process.pid  # the browser leads its own process group (start_new_session)
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        deadline = time.monotonic() + 10.0
        try:
            os.killpg(group, signal.SIGTERM)  # children it left behind, if any
            while time.monotonic() < deadline:  # until the whole group has gone
                os.killpg(group, 0)
                time.sleep(0.1)
            os.killpg(group, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.close(self._to_browser)
        os.close(self._from_browser)


def screenshot(url: str, out: str, chromium: str, width: int, height: int, settle_s: float, timeout_s: float,
               scaled_width: int) -> None:
    with tempfile.TemporaryDirectory() as profile:
        browser = DevTools(chromium, width, height, profile)
        try:
            target = browser.call("Target.createTarget", url="about:blank")["targetId"]
            session = browser.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
            browser.call("Emulation.setDeviceMetricsOverride", session, width=width, height=height,
                         deviceScaleFactor=1, mobile=False)
            browser.call("Page.navigate", session, url=url)
            deadline = time.monotonic() + timeout_s
            while True:  # the viewer's wasm bundle loads behind a "Loading ..." page
                text = browser.call("Runtime.evaluate", session, expression="document.body ? document.body.innerText : ''",
                                    returnByValue=True)["result"].get("value", "")
                if text is not None and "Loading" not in text and browser.call(
                        "Runtime.evaluate", session, expression="document.querySelector('canvas') !== null",
                        returnByValue=True)["result"].get("value"):
                    break
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the page did not finish loading in {timeout_s:.0f} s (it shows: {text[:200]!r})")
                time.sleep(0.5)
            time.sleep(settle_s)  # the recording streams in and the views draw it
            data = browser.call("Page.captureScreenshot", session, format="png")["data"]
        finally:
            browser.close()
    image = cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise RuntimeError("chromium returned no picture")
    if scaled_width and image.shape[1] > scaled_width:
        h = round(image.shape[0] * scaled_width / image.shape[1])
        image = cv2.resize(image, (scaled_width, h), interpolation=cv2.INTER_AREA)
    cv2.imwrite(out, image, [cv2.IMWRITE_PNG_COMPRESSION, 9])


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url")
    parser.add_argument("out")
    parser.add_argument("--chromium", default="chromium")
    parser.add_argument("--size", default="1800x1100", help="window size, WIDTHxHEIGHT")
    parser.add_argument("--width", type=int, default=1200, help="width of the saved picture (0: as taken)")
    parser.add_argument("--settle", type=float, default=40.0, help="seconds to wait after the page has loaded")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds the page may take to load")
    args = parser.parse_args(argv)
    w, h = (int(v) for v in args.size.split("x"))
    screenshot(args.url, args.out, args.chromium, w, h, args.settle, args.timeout, args.width)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
