"""A headless-Chromium check of a report page, for the tests (not part of the package).

:func:`inspect_in_chromium` opens a page in Debian's Chromium (``/usr/bin/chromium``) through the
DevTools protocol over ``--remote-debugging-pipe`` (standard library only: no websocket, selenium or
playwright) and returns what rendered, the console errors, any request that left ``data:``/
``file:``, and a screenshot. The page itself (see :mod:`loiter.report`) marks
``<html data-report-check="ok">`` when every image decoded and every table is present.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

__all__ = ["CHROMIUM_FLAGS", "find_chromium", "inspect_in_chromium"]


#: Flags for a quiet, offline headless Chromium (root needs --no-sandbox).
CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--no-default-browser-check", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--disable-extensions", "--disable-dev-shm-usage", "--mute-audio")


def find_chromium() -> str | None:
    """Path of a system Chromium: ``$LOITER_CHROMIUM``, else ``chromium``/``chromium-browser`` on PATH,
    else ``/usr/bin/chromium``; ``None`` when there is none (install: ``apt-get install chromium``)."""
    env = os.environ.get("LOITER_CHROMIUM")
    if env:
        return env if os.access(env, os.X_OK) else None
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return "/usr/bin/chromium" if os.access("/usr/bin/chromium", os.X_OK) else None


class _Pipe:
    """A minimal DevTools-protocol client over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out,
    messages are JSON terminated by NUL)."""

    def __init__(self, chromium: str, flags, timeout: float):
        self.timeout = timeout
        self.profile = tempfile.mkdtemp(prefix="loiter-chromium-")
        self._err = tempfile.TemporaryFile()
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()

        def child():  # fds 3 and 4 of the browser; go through high fds so that the dup2s cannot clash
            a = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD, 10)
            b = fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD, 10)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen(
            [chromium, *flags, "--remote-debugging-pipe", f"--user-data-dir={self.profile}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._err,
            preexec_fn=child, close_fds=False)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []

    def send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        return self._id

    def _read(self, deadline: float) -> None:
        left = deadline - time.monotonic()
        ready, _, _ = select.select([self._r], [], [], max(left, 0.0))
        if not ready:
            raise TimeoutError("Chromium did not answer in time")
        chunk = os.read(self._r, 1 << 20)
        if not chunk:
            raise RuntimeError("Chromium closed the DevTools pipe: " + self.stderr_tail())
        self._buf += chunk

    def _drain(self) -> list[dict]:
        msgs = []
        while b"\0" in self._buf:
            raw, self._buf = self._buf.split(b"\0", 1)
            msgs.append(json.loads(raw))
        return msgs

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        want = self.send(method, params, session)
        deadline = time.monotonic() + self.timeout
        while True:
            for m in self._drain():
                if m.get("id") == want:
                    if "error" in m:
                        raise RuntimeError(f"{method}: {m['error'].get('message')}")
                    return m.get("result", {})
                self.events.append(m)
            self._read(deadline)

    def stderr_tail(self, n: int = 2000) -> str:
        try:
            self._err.seek(0, os.SEEK_END)
            size = self._err.tell()
            self._err.seek(max(size - n, 0))
            return self._err.read().decode(errors="replace").strip()
        except (OSError, ValueError):
            return ""

    def close(self) -> None:
        try:
            self.send("Browser.close")
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()
            self.proc.wait(timeout=10)
        finally:
            for fd in (self._w, self._r):
                try:
                    os.close(fd)
                except OSError:
                    pass
            self._err.close()
            shutil.rmtree(self.profile, ignore_errors=True)


_PROBE = """
(async () => {
  if (document.readyState !== 'complete') { await new Promise(r => addEventListener('load', r, {once: true})); }
  const root = document.documentElement;
  for (let k = 0; k < 100 && root.getAttribute('data-report-check') === 'pending'; k++) {
    await new Promise(r => setTimeout(r, 50));
  }
  const ext = [...document.querySelectorAll('[src],[href]')]
    .map(e => e.getAttribute('src') || e.getAttribute('href'))
    .filter(u => /^(https?:)?\\/\\//i.test(u));
  return JSON.stringify({
    title: document.title,
    report_check: root.getAttribute('data-report-check'),
    images: [...document.images].map(i => ({alt: i.alt, file: i.getAttribute('data-file'), complete: i.complete,
        naturalWidth: i.naturalWidth, naturalHeight: i.naturalHeight, data_uri: i.src.startsWith('data:')})),
    tables: [...document.querySelectorAll('table')].map(t => t.getAttribute('data-table')),
    expected_tables: parseInt(root.getAttribute('data-expected-tables') || '-1', 10),
    expected_images: parseInt(root.getAttribute('data-expected-images') || '-1', 10),
    external_refs: ext,
    height: document.documentElement.scrollHeight,
  });
})()
"""


def inspect_in_chromium(html_path: str | Path, *, screenshot: str | Path | None = None, chromium: str | None = None,
                        window=(1400, 3000), timeout: float = 60.0) -> dict:
    """Open ``html_path`` in headless Chromium and report what rendered.

    Returns a dict: ``report_check`` (the page's own check, see the module doc), ``images`` (count),
    ``images_rendered`` (``naturalWidth > 0``), ``image_details``, ``tables`` (their ``data-table``
    names), ``expected_tables``/``expected_images``, ``console_errors`` (console errors and warnings
    of level error, uncaught exceptions, failed loads, CSP violations), ``requests`` (every URL the
    page asked for that is not ``data:``/``file:``/``about:``), ``external_refs`` (``src``/``href``
    to ``http(s)://``), ``screenshot`` (path, when asked: the ``window``-sized viewport as PNG).

    Raises
    ------
    FileNotFoundError
        No Chromium (install Debian's: ``apt-get install chromium``).
    """
    chromium = chromium or find_chromium()
    if not chromium:
        raise FileNotFoundError("no Chromium found: install it with `apt-get install -y chromium`")
    url = Path(html_path).resolve().as_uri()
    flags = (*CHROMIUM_FLAGS, f"--window-size={window[0]},{window[1]}")
    cdp = _Pipe(chromium, flags, timeout)
    try:
        target = cdp.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        sid = cdp.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for method in ("Runtime.enable", "Log.enable", "Page.enable", "Network.enable"):
            cdp.call(method, session=sid)
        cdp.call("Emulation.setDeviceMetricsOverride", {"width": window[0], "height": window[1],
                                                        "deviceScaleFactor": 1, "mobile": False}, session=sid)
        nav = cdp.call("Page.navigate", {"url": url}, session=sid)
        if nav.get("errorText"):
            raise RuntimeError(f"navigation failed: {nav['errorText']}")
        res = cdp.call("Runtime.evaluate", {"expression": _PROBE, "awaitPromise": True, "returnByValue": True},
                       session=sid)
        if "exceptionDetails" in res:
            raise RuntimeError(f"probe failed: {res['exceptionDetails'].get('text')}")
        info = json.loads(res["result"]["value"])
        shot = None
        if screenshot is not None:
            data = cdp.call("Page.captureScreenshot", {"format": "png"}, session=sid)["data"]
            shot = Path(screenshot)
            shot.parent.mkdir(parents=True, exist_ok=True)
            shot.write_bytes(base64.b64decode(data))
        cdp.call("Runtime.evaluate", {"expression": "1"}, session=sid)  # flush pending events
    finally:
        cdp.close()
    errors, requests = [], []
    for ev in cdp.events:
        meth, prm = ev.get("method"), ev.get("params", {})
        if meth == "Runtime.exceptionThrown":
            d = prm.get("exceptionDetails", {})
            errors.append("exception: " + str(d.get("exception", {}).get("description") or d.get("text")))
        elif meth == "Runtime.consoleAPICalled" and prm.get("type") in ("error", "assert"):
            errors.append("console." + prm["type"] + ": " + " ".join(str(a.get("value", a.get("description", "")))
                                                                  for a in prm.get("args", [])))
        elif meth == "Log.entryAdded" and prm.get("entry", {}).get("level") == "error":
            errors.append("log: " + prm["entry"].get("text", ""))
        elif meth == "Network.requestWillBeSent":
            u = prm.get("request", {}).get("url", "")
            if not u.startswith(("data:", "file:", "about:")):
                requests.append(u)
        elif meth == "Network.loadingFailed" and not prm.get("canceled"):
            errors.append("load failed: " + prm.get("errorText", ""))
    imgs = info["images"]
    return {"report_check": info["report_check"], "title": info["title"], "images": len(imgs),
            "images_rendered": sum(1 for i in imgs if i["complete"] and i["naturalWidth"] > 0),
            "image_details": imgs, "tables": info["tables"], "expected_tables": info["expected_tables"],
            "expected_images": info["expected_images"], "console_errors": errors, "requests": requests,
            "external_refs": info["external_refs"], "page_height": info["height"],
            "screenshot": str(shot) if shot else None, "chromium": chromium}
