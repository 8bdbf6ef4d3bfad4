"""A headless Chromium driven through chromedriver's W3C WebDriver protocol (plain HTTP and JSON:
no Selenium needed), for the console's tests. Debian's `chromium` and `chromium-driver`."""

import base64
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.error
import urllib.request

ELEMENT = "element-6066-11e4-a52e-4f735466cecf"  # the W3C key of an element reference


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def until(condition, timeout, what):
    """Polls `condition` until it returns a true value (returned) or `timeout` s pass (fails,
    naming `what`): the wait of a browser test for something the page does by itself."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


class Browser:
    def __init__(self, profile_dir, width=1400, height=1000):
        driver = shutil.which("chromedriver") or "/usr/bin/chromedriver"
        binary = shutil.which("chromium") or "/usr/bin/chromium"
        if not os.access(driver, os.X_OK) or not os.access(binary, os.X_OK):
            raise AssertionError("chromium and chromedriver are needed (deploy/install-deps.sh "
                                 "installs Debian's chromium and chromium-driver)")
        self.port = free_port()
        self.log = open(os.path.join(profile_dir, "chromedriver.log"), "w")
        self.process = subprocess.Popen([driver, f"--port={self.port}"], stdout=self.log,
                                        stderr=subprocess.STDOUT)
        self.base = f"http://127.0.0.1:{self.port}"
        until(self._ready, 30, "chromedriver to start")
        caps = {"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": binary,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                         "--disable-dev-shm-usage", f"--window-size={width},{height}",
                         f"--user-data-dir={os.path.join(profile_dir, 'chromium')}"]}}}}
        self.session = self._call("POST", "/session", caps)["sessionId"]

    def _ready(self):
        try:
            with urllib.request.urlopen(self.base + "/status", timeout=2) as r:
                return json.load(r)["value"].get("ready")
        except (OSError, ValueError, KeyError):
            return False

    def _call(self, method, path, body=None):
        data = json.dumps(body if body is not None else {}).encode() if method == "POST" else None
        request = urllib.request.Request(self.base + path, data=data, method=method,
                                         headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=120) as r:
                return json.load(r)["value"]
        except urllib.error.HTTPError as e:
            raise AssertionError(f"WebDriver {method} {path}: {e.code} {e.read()[:2000]!r}")

    def _session(self, method, path, body=None):
        return self._call(method, f"/session/{self.session}{path}", body)

    def get(self, url):
        self._session("POST", "/url", {"url": url})

    def run(self, script, *args):
        return self._session("POST", "/execute/sync", {"script": script, "args": list(args)})

    def find_all(self, css):
        found = self._session("POST", "/elements", {"using": "css selector", "value": css})
        return [e[ELEMENT] for e in found]

    def click(self, element):
        self._session("POST", f"/element/{element}/click")

    def text(self, element):
        return self._session("GET", f"/element/{element}/text")

    def dismiss_confirms(self):
        """Makes window.confirm answer yes (the console asks before some actions)."""
        self.run("window.confirm = function () { return true; };")

    def screenshot(self, path):
        with open(path, "wb") as out:
            out.write(base64.b64decode(self._session("GET", "/screenshot")))

    def close(self):
        try:
            self._call("DELETE", f"/session/{self.session}")
        except AssertionError:
            pass
        self.process.terminate()
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.log.close()
