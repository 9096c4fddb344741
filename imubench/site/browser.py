"""A minimal headless-Chromium driver over the DevTools protocol, for testing and screenshotting the site.

It drives a system Chromium (Debian's ``chromium``; or ``$IMUBENCH_CHROMIUM``) through
``--remote-debugging-pipe``: JSON messages separated by NUL bytes on file descriptors 3 (to the
browser) and 4 (from it). Only the standard library is used, so nothing is downloaded: no Playwright,
no browser build, no websocket client. Clicks are real mouse events at the element's centre (CSS px).

Command line (the documented way to make the screenshots in ``docs/``)::

    python -m imubench.site.browser shot SITE/index.html docs/site-index.png --width 1100 --height 900
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import os
import queue
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ENV_VAR = "IMUBENCH_CHROMIUM"
_CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class BrowserError(RuntimeError):
    """Chromium could not be started, or a page did not behave as the caller expected."""


def find_chromium() -> str | None:
    """Path of a Chromium executable (``$IMUBENCH_CHROMIUM`` first, then ``chromium`` etc. on PATH), or None."""
    if os.environ.get(ENV_VAR):
        return os.environ[ENV_VAR] if Path(os.environ[ENV_VAR]).exists() else None
    for name in _CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    return None


class Chromium:
    """One headless Chromium with one page; use as a context manager.

    ``errors`` collects every console error, uncaught exception and failed resource load seen so far
    (as one-line strings), across navigations.
    """

    def __init__(self, executable: str | None = None, width: int = 1100, height: int = 900, timeout: float = 30.0):
        exe = executable or find_chromium()
        if exe is None:
            raise BrowserError(f"no Chromium found (install Debian's `chromium` or set ${ENV_VAR})")
        self.timeout = timeout
        self.errors: list[str] = []
        self._events: list[dict[str, Any]] = []
        self._inbox: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self._next_id = 0
        self._profile = tempfile.mkdtemp(prefix="imubench-chromium-")
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def _fds() -> None:  # runs in the child before exec: the protocol wants exactly fds 3 and 4
            a, b = os.dup(to_browser_r), os.dup(from_browser_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        args = [exe, "--headless=new", "--remote-debugging-pipe", f"--user-data-dir={self._profile}",
                "--no-sandbox",  # root in CI and containers: the setuid sandbox is unavailable there
                "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run", "--no-default-browser-check",
                "--disable-extensions", "--disable-background-networking", "--disable-sync",
                "--hide-scrollbars", "--mute-audio", f"--window-size={width},{height}", "about:blank"]  # fmt: skip
        self._proc = subprocess.Popen(args, pass_fds=(3, 4), preexec_fn=_fds, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        target = self.call("Target.createTarget", {"url": "about:blank"}, session=False)["targetId"]
        self._session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True},
                                  session=False)["sessionId"]  # fmt: skip
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})  # fmt: skip

    # -- protocol ---------------------------------------------------------------------------------
    def _read(self) -> None:
        buf = b""
        while True:
            try:
                chunk = os.read(self._from_browser, 1 << 16)
            except OSError:
                chunk = b""
            if not chunk:
                self._inbox.put(None)
                return
            buf += chunk
            *messages, buf = buf.split(b"\0")
            for m in messages:
                if m:
                    self._inbox.put(json.loads(m))

    def _receive(self, deadline: float) -> dict[str, Any]:
        left = deadline - time.monotonic()
        if left <= 0:
            raise BrowserError(f"Chromium did not answer within {self.timeout:g} s")
        try:
            msg = self._inbox.get(timeout=left)
        except queue.Empty:
            raise BrowserError(f"Chromium did not answer within {self.timeout:g} s") from None
        if msg is None:
            raise BrowserError(f"Chromium exited (rc {self._proc.poll()})")
        if "method" in msg:
            self._note(msg)
        return msg

    def _note(self, event: dict[str, Any]) -> None:
        self._events.append(event)
        method, p = event["method"], event.get("params", {})
        if method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            self.errors.append(f"console.{p['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            self.errors.append(f"uncaught: {d.get('exception', {}).get('description') or d.get('text')}")
        elif method == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            e = p["entry"]
            self.errors.append(f"log: {e.get('text')} {e.get('url', '')}".strip())

    def call(self, method: str, params: dict[str, Any] | None = None, session: bool = True) -> dict[str, Any]:
        """Send one protocol command and return its result (raises :class:`BrowserError` on a protocol error)."""
        self._next_id += 1
        msg: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = self._session
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while True:
            reply = self._receive(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})

    def wait_event(self, method: str, since: int = 0) -> dict[str, Any]:
        """The first event named ``method`` received at or after index ``since`` of the event log."""
        deadline = time.monotonic() + self.timeout
        while True:
            for e in self._events[since:]:
                if e["method"] == method:
                    return e
            self._receive(deadline)

    # -- page -------------------------------------------------------------------------------------
    def goto(self, url: str) -> None:
        """Navigate and wait for the load event."""
        mark = len(self._events)
        reply = self.call("Page.navigate", {"url": url})
        if reply.get("errorText"):
            raise BrowserError(f"cannot open {url}: {reply['errorText']}")
        self.wait_event("Page.loadEventFired", mark)

    def eval(self, expression: str) -> Any:
        """Evaluate JavaScript in the page and return its JSON value."""
        reply = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True})
        if "exceptionDetails" in reply:
            d = reply["exceptionDetails"]
            raise BrowserError(f"JavaScript error: {d.get('exception', {}).get('description') or d.get('text')}")
        return reply.get("result", {}).get("value")

    def click(self, selector: str, navigates: bool = False) -> None:
        """Click the first element matching ``selector`` with a real mouse press and release at its centre."""
        box = self.eval(f"""(() => {{ const e = document.querySelector({json.dumps(selector)});
            if (!e) return null; e.scrollIntoView({{block: 'center', inline: 'center'}});
            const r = e.getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; }})()""")
        if box is None:
            raise BrowserError(f"no element matches {selector!r} on {self.eval('location.href')}")
        mark = len(self._events)
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", {"type": kind, "x": box[0], "y": box[1], "button": "left",
                                                   "clickCount": 1})  # fmt: skip
        if navigates:
            self.wait_event("Page.loadEventFired", mark)

    def screenshot(self, path: str | os.PathLike[str], full_height: int | None = None, top: int = 0) -> Path:
        """Write a PNG of the viewport, or of ``full_height`` CSS px of the page from ``top`` down."""
        params: dict[str, Any] = {"format": "png"}
        if full_height:
            width = self.eval("document.documentElement.clientWidth")
            height = max(1, min(full_height, self.eval("document.documentElement.scrollHeight") - top))
            params |= {"captureBeyondViewport": True, "clip": {"x": 0, "y": top, "width": width, "height": height,
                                                               "scale": 1}}  # fmt: skip
        data = self.call("Page.captureScreenshot", params)["data"]
        out = Path(path)
        out.write_bytes(base64.b64decode(data))
        return out

    def close(self) -> None:
        """Close the browser and remove its temporary profile."""
        try:
            if self._proc.poll() is None:
                os.write(self._to_browser, json.dumps({"id": 0, "method": "Browser.close"}).encode() + b"\0")
                self._proc.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            self._proc.kill()
            self._proc.wait()
        finally:
            for fd in (self._to_browser, self._from_browser):
                with contextlib.suppress(OSError):
                    os.close(fd)
            shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m imubench.site.browser",
                                description="Screenshot a page of the site with headless Chromium.")  # fmt: skip
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("shot", help="write a PNG of PAGE")
    s.add_argument("page", help="HTML file (or URL)")
    s.add_argument("png", help="output PNG")
    s.add_argument("--width", type=int, default=1100)
    s.add_argument("--height", type=int, default=900, help="height in CSS px of the captured part of the page")
    s.add_argument("--top", type=int, default=0, help="where the captured part starts (CSS px from the top)")
    a = p.parse_args(argv)
    url = a.page if "://" in a.page else Path(a.page).resolve().as_uri()
    with Chromium(width=a.width, height=a.height) as b:
        b.goto(url)
        b.screenshot(a.png, full_height=a.height, top=a.top)
        if b.errors:
            raise SystemExit("page had errors:\n" + "\n".join(b.errors))
    print(a.png)


if __name__ == "__main__":
    _main()
