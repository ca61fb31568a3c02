"""A small Chrome DevTools Protocol client for the browser test: Debian's Chromium, headless, offline.

Chromium is started with ``--remote-debugging-port=0``; it writes the port it chose to
``DevToolsActivePort`` in its (fresh, empty) profile directory. One websocket to the browser carries
every command; the page is a target attached in flat mode (its commands carry the session id). A reader
thread hands each answer to its caller and keeps the events: the page's requests (so a test can prove
that nothing left the machine), console messages and uncaught exceptions.

Waiting is always on a condition: :meth:`Page.wait_for` evaluates a JavaScript expression until it is
truthy or a deadline passes, and then fails with the expression and the page's state.
"""

from __future__ import annotations

import base64
import itertools
import json
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from websockets.sync.client import ClientConnection, connect

CHROMIUM = "/usr/bin/chromium"
#: The flags an offline machine needs: no network of Chromium's own, no sandbox (root in a container).
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-extensions",
    "--mute-audio",
    "--hide-scrollbars",
)


class ProtocolError(RuntimeError):
    """Chromium answered a command with an error."""


class Connection:
    """The websocket to the browser: numbered commands, answers matched by id, events collected."""

    def __init__(self, socket: ClientConnection) -> None:
        self.socket = socket
        self.ids = itertools.count(1)
        self.pending: dict[int, dict[str, Any]] = {}
        self.arrived = threading.Condition()
        self.events: list[dict[str, Any]] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        with suppress(Exception):
            for raw in self.socket:
                message = json.loads(raw)
                with self.arrived:
                    if "id" in message:
                        self.pending[message["id"]] = message
                    else:
                        self.events.append(message)
                    self.arrived.notify_all()

    def call(self, method: str, session: str | None = None, timeout_s: float = 30.0, **params: Any) -> Any:
        ident = next(self.ids)
        message: dict[str, Any] = {"id": ident, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        self.socket.send(json.dumps(message))
        deadline = time.monotonic() + timeout_s
        with self.arrived:
            while ident not in self.pending:
                left = deadline - time.monotonic()
                if left <= 0 or not self.reader.is_alive():
                    raise TimeoutError(f"no answer to {method} within {timeout_s} s")
                self.arrived.wait(left)
            answer = self.pending.pop(ident)
        if "error" in answer:
            raise ProtocolError(f"{method}: {answer['error']}")
        return answer.get("result", {})


class Page:
    """One tab: navigation, script evaluation, waits on conditions, input and screenshots."""

    def __init__(self, connection: Connection, session: str) -> None:
        self.connection = connection
        self.session = session

    def call(self, method: str, **params: Any) -> Any:
        return self.connection.call(method, self.session, **params)

    def events(self, method: str) -> list[dict[str, Any]]:
        """The params of every event ``method`` of this page so far."""
        with self.connection.arrived:
            return [
                e["params"]
                for e in self.connection.events
                if e.get("method") == method and e.get("sessionId") == self.session
            ]

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression (promises awaited); raises for a script error."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            text = details.get("exception", {}).get("description") or details.get("text")
            raise AssertionError(f"script error in {expression!r}: {text}")
        return result["result"].get("value")

    def wait_for(self, expression: str, *, timeout_s: float = 30.0, what: str | None = None) -> Any:
        """Evaluate ``expression`` until it is truthy; its value. Fails after ``timeout_s`` with the state."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                state = self.evaluate(
                    "JSON.stringify({state: document.body && document.body.dataset.state, "
                    "banner: (document.getElementById('banner') || {}).textContent, url: location.href})"
                )
                raise AssertionError(
                    f"waited {timeout_s} s for {what or expression!r}; page: {state}; "
                    f"exceptions: {self.exceptions()}"
                )
            time.sleep(0.05)  # a polling interval, not a synchronisation: the condition decides

    def navigate(self, url: str, *, timeout_s: float = 30.0) -> None:
        self.call("Page.navigate", url=url)
        self.wait_for(
            f"location.href === {json.dumps(url)} && document.readyState === 'complete'",
            timeout_s=timeout_s,
            what=f"{url} loaded",
        )

    def reload(self, *, timeout_s: float = 30.0) -> None:
        marker = f"reload-{time.monotonic_ns()}"
        self.evaluate(f"window.__marker = {json.dumps(marker)}")
        self.call("Page.reload", ignoreCache=True)
        self.wait_for(
            f"window.__marker !== {json.dumps(marker)} && document.readyState === 'complete'",
            timeout_s=timeout_s,
            what="the page reloaded",
        )

    def set_viewport(self, width: int, height: int) -> None:
        """Resize the page's viewport (CSS pixels), as a window of that size would be."""
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )

    def click(self, selector: str) -> None:
        """A real mouse click in the middle of the element (scrolled into view first)."""
        box = self.wait_for(
            f"(() => {{ const e = document.querySelector({json.dumps(selector)}); if (!e) return null; "
            "e.scrollIntoView({block: 'center'}); const r = e.getBoundingClientRect(); "
            "return r.width && r.height ? {x: r.x + r.width / 2, y: r.y + r.height / 2} : null; })()",
            what=f"{selector} visible",
        )
        for kind in ("mousePressed", "mouseReleased"):
            self.call(
                "Input.dispatchMouseEvent", type=kind, x=box["x"], y=box["y"], button="left", clickCount=1
            )

    def type_into(self, selector: str, text: str) -> None:
        """Focus the element and type ``text`` as keyboard input."""
        self.wait_for(
            f"(() => {{ const e = document.querySelector({json.dumps(selector)}); "
            "if (!e || e.offsetParent === null) return false; e.focus(); "
            "return document.activeElement === e; })()",
            what=f"{selector} focused",
        )
        self.call("Input.insertText", text=text)

    def press_enter(self) -> None:
        key = {"key": "Enter", "code": "Enter", "windowsVirtualKeyCode": 13}
        self.call("Input.dispatchKeyEvent", type="keyDown", text="\r", **key)
        self.call("Input.dispatchKeyEvent", type="keyUp", **key)

    def screenshot(self, path: Path) -> bytes:
        """A PNG of the whole page (not only the viewport), written to ``path``."""
        metrics = self.call("Page.getLayoutMetrics")
        size = metrics.get("cssContentSize") or metrics["contentSize"]
        clip = {"x": 0, "y": 0, "width": size["width"], "height": size["height"], "scale": 1}
        shot = self.call("Page.captureScreenshot", format="png", captureBeyondViewport=True, clip=clip)
        data = base64.b64decode(shot["data"])
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        return data

    def requested_urls(self) -> list[str]:
        return [e["request"]["url"] for e in self.events("Network.requestWillBeSent")]

    def exceptions(self) -> list[str]:
        return [
            e["exceptionDetails"].get("exception", {}).get("description") or e["exceptionDetails"]["text"]
            for e in self.events("Runtime.exceptionThrown")
        ]

    def console_errors(self) -> list[str]:
        return [
            " ".join(str(a.get("value", a.get("description", ""))) for a in e["args"])
            for e in self.events("Runtime.consoleAPICalled")
            if e["type"] in ("error", "assert")
        ]

    def log_errors(self) -> list[str]:
        """Browser-side errors: failed loads, CSP violations."""
        return [
            f"{e['entry']['text']} {e['entry'].get('url', '')}".strip()
            for e in self.events("Log.entryAdded")
            if e["entry"]["level"] == "error"
        ]


@contextmanager
def chromium(profile: Path, *, width: int = 1440, height: int = 1000) -> Iterator[Page]:
    """A headless Chromium with an empty profile in ``profile`` and one page; closed afterwards."""
    profile.mkdir(parents=True, exist_ok=True)
    log = (profile.parent / "chromium.log").open("w")
    process = subprocess.Popen(
        [
            CHROMIUM,
            *FLAGS,
            f"--user-data-dir={profile}",
            "--remote-debugging-port=0",
            "--remote-allow-origins=*",
            f"--window-size={width},{height}",
            "about:blank",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.exists() and len(port_file.read_text().splitlines()) >= 2):
            if process.poll() is not None:
                raise RuntimeError(f"chromium exited with {process.returncode}; see {log.name}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"chromium did not open its debugging port; see {log.name}")
            time.sleep(0.05)
        port, path = port_file.read_text().splitlines()[:2]
        with connect(f"ws://127.0.0.1:{port}{path}", max_size=None, open_timeout=30) as socket:
            connection = Connection(socket)
            target = connection.call("Target.createTarget", url="about:blank")["targetId"]
            session = connection.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
            page = Page(connection, session)
            for domain in ("Page", "Runtime", "Network", "Log"):
                page.call(f"{domain}.enable")
            page.set_viewport(width, height)
            yield page
            with suppress(Exception):
                connection.call("Browser.close", timeout_s=10)
    finally:
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        log.close()
