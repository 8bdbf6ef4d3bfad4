"""attractor-web in a real browser (headless Chromium through chromedriver) against a real,
secured attractord on loopback: a robot teaches a skill, a viewer's console and an operator's
console show it, a version learned while a page is open appears, an operator with the access
token pins a version by clicking, a console without the token shows no action and refuses the
POST, and text from the bus (a note with a script) renders as text. The pages' screenshots (the
README's) are written to ATTRACTOR_WEB_SCREENSHOTS.

ctest runs it (web/CMakeLists.txt) with PYTHONPATH at the build's python/ and python/tests (the
Python suite's helpers: a DDS domain, attractord, attractorctl, a synthetic motion)."""

import json
import os
import pathlib
import queue
import subprocess
import sys
import threading
import urllib.error
import urllib.parse
import urllib.request

import pytest

from browser import Browser, until
from conftest import ROOT, Daemon, Domain, ctl, motion, write_csv

SKILL = "reach"


def web_program():
    path = os.environ.get("ATTRACTOR_WEB")
    if not path or not os.access(path, os.X_OK):
        pytest.fail("ATTRACTOR_WEB is not set to the built attractor-web (run through ctest)")
    return path


class Web:
    """attractor-web on a free loopback port; its URL (and token) read from what it prints."""

    def __init__(self, domain, identity, folder, *extra):
        self.token_file = pathlib.Path(folder) / "token"
        self.log_path = pathlib.Path(folder) / "attractor-web.log"
        self.process = subprocess.Popen(
            [web_program(), "--listen", "127.0.0.1:0", "--domain", str(domain), "--identity",
             str(identity), "--token-file", str(self.token_file), "--poll", "0.3", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines = queue.Queue()
        self.output = []
        threading.Thread(target=self._read, daemon=True).start()
        self.url = None
        while self.url is None:
            line = self.lines.get(timeout=60)
            assert line is not None, "attractor-web exited:\n" + "".join(self.output)
            if "listening on " in line:
                self.url = line.split("listening on ", 1)[1].strip()
        self.token = self.token_file.read_text().strip() if self.token_file.exists() else None

    def _read(self):
        for line in self.process.stdout:
            self.output.append(line)
            self.lines.put(line)
        self.lines.put(None)

    def stop(self):
        self.process.terminate()
        self.process.wait(timeout=30)
        self.log_path.write_text("".join(self.output))


def http(url, method="GET", data=None, headers=None):
    """(status, body text) of a request, errors included."""
    body = data.encode() if isinstance(data, str) else data
    request = urllib.request.Request(url, data=body, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(request, timeout=60) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    ids = tmp_path_factory.mktemp("identities")
    subprocess.run([str(ROOT / "deploy/security/make-identities.sh"), str(ids), "--daemon", "d1",
                    "--robot", f"r1:{SKILL}", "--operator", "op1", "--viewer", "v1"], check=True,
                   capture_output=True)
    daemon = Daemon(tmp_path_factory.mktemp("daemon"), Domain.take(), "--identity",
                    str(ids / "d1"))
    data = tmp_path_factory.mktemp("data")
    csvs = [write_csv(motion(n_demos=3, seed=s), data / f"batch{s}.csv") for s in (5, 6)]
    viewer = Web(daemon.domain, ids / "v1", tmp_path_factory.mktemp("web-viewer"))
    operator = Web(daemon.domain, ids / "op1", tmp_path_factory.mktemp("web-operator"))
    browser = Browser(str(tmp_path_factory.mktemp("browser")))
    shots = pathlib.Path(os.environ.get("ATTRACTOR_WEB_SCREENSHOTS",
                                        tmp_path_factory.mktemp("screenshots")))
    shots.mkdir(parents=True, exist_ok=True)
    env = {"ids": ids, "daemon": daemon, "csvs": csvs, "viewer": viewer, "operator": operator,
           "browser": browser, "shots": shots}
    yield env
    browser.close()
    viewer.stop()
    operator.stop()
    daemon.stop()
    sys.stderr.write(f"--- attractord log ---\n{daemon.text()[-4000:]}\n"
                     f"--- operator console ---\n{''.join(operator.output)[-3000:]}\n")


def as_(env, name, *args):
    return ctl("--domain", env["daemon"].domain, "--identity", env["ids"] / name, *args)


def submit(env, csv):
    out = as_(env, "r1", "--json", "submit", SKILL, csv, "--wait").stdout
    return json.loads([l for l in out.splitlines() if l.startswith("{")][-1])


def show(env, version=None):
    args = ["--json", "show", SKILL] + (["--version", str(version)] if version else [])
    return json.loads(as_(env, "v1", *args).stdout.splitlines()[-1])


def rows(browser, css):
    return browser.run(f"return Array.from(document.querySelectorAll({css!r}))"
                       ".map(function (e) { return e.getAttribute('data-version') || "
                       "e.getAttribute('data-skill') || e.getAttribute('data-batch'); });")


def test_console_in_a_browser(setup):
    env = setup
    browser, viewer, operator = env["browser"], env["viewer"], env["operator"]
    assert viewer.token is None, "a viewer's console has no token"
    assert operator.token and len(operator.token) >= 32
    assert "read-only console" in "".join(viewer.output)

    # A robot teaches the skill: the skills page lists it, with its active version and K.
    first = submit(env, env["csvs"][0])
    assert first["outcome"]["status"] == "learned", first
    v1 = show(env)
    browser.get(viewer.url + "/")
    assert rows(browser, "#skills tr[data-skill]") == [SKILL]
    cells = browser.run("return Array.from(document.querySelectorAll('#skills tbody td'))"
                        ".map(function (c) { return c.textContent; });")
    assert cells[1].startswith("v1") and cells[2] == str(v1["K"]), cells
    browser.screenshot(str(env["shots"] / "skills.png"))

    # The version page: its figure (the plotting library's SVG) has one hover ellipse per
    # Gaussian and panel; a 2-D model has one panel: K ellipses.
    browser.get(f"{viewer.url}/skills/{SKILL}/versions/1")
    eig = browser.run("return document.querySelectorAll('#eigenvalues td.num').length;")
    assert eig == 2 * v1["K"]
    browser.get(f"{viewer.url}/skills/{SKILL}/versions/1/figure.svg")
    ellipses = browser.run("return document.querySelectorAll('ellipse.gaussian').length;")
    assert ellipses == v1["K"], (ellipses, v1["K"])
    browser.get(f"{viewer.url}/skills/{SKILL}/versions/1")
    until(lambda: browser.run("var o = document.getElementById('figure');"
                              "return o && o.contentDocument && "
                              "o.contentDocument.querySelectorAll('ellipse.gaussian').length;"),
          30, "the figure to load in the version page")
    browser.screenshot(str(env["shots"] / "version.png"))

    # A version learned while the skill page is open appears without a reload.
    browser.get(f"{viewer.url}/skills/{SKILL}")
    assert rows(browser, "#versions tr[data-version]") == ["1"]
    browser.run("window.__same_document = true;")
    second = submit(env, env["csvs"][1])
    assert second["outcome"]["status"] == "learned", second
    until(lambda: rows(browser, "#versions tr[data-version]") == ["2", "1"], 30,
          "v2 to appear on the open page")
    assert browser.run("return window.__same_document === true;"), "the page was reloaded"
    assert show(env)["version"] == 2

    # The viewer's console: no action controls, and a POST is refused whatever it carries.
    assert browser.find_all("button[data-action]") == []
    status, body = http(f"{viewer.url}/skills/{SKILL}/pin", "POST", "version=1")
    assert status == 403 and "read-only" in body
    status, body = http(f"{viewer.url}/api/skills/{SKILL}/pin", "POST", "version=1",
                        {"Authorization": f"Bearer {operator.token}"})
    assert status == 403 and json.loads(body)["status"] == "forbidden"

    # The operator's console without the token: no buttons, the POST refused, nothing changed.
    browser.get(f"{operator.url}/skills/{SKILL}")
    assert browser.find_all("button[data-action]") == []
    assert browser.find_all("#login")
    status, body = http(f"{operator.url}/skills/{SKILL}/pin", "POST", "version=1")
    assert status == 403 and "access token" in body
    status, _ = http(f"{operator.url}/api/skills/{SKILL}/pin", "POST", "version=1",
                     {"Authorization": "Bearer " + "0" * 64})
    assert status == 403
    status, _ = http(f"{operator.url}/login?token=wrong")
    assert status == 403
    assert show(env)["version"] == 2

    # With the token: a click on v1's Pin makes v1 active, as attractorctl sees it.
    browser.get(f"{operator.url}/login?token={operator.token}")
    browser.get(f"{operator.url}/skills/{SKILL}")
    pins = browser.find_all("tr[data-version='1'] button[data-action='pin']")
    assert len(pins) == 1
    browser.screenshot(str(env["shots"] / "skill-operator.png"))
    browser.click(pins[0])
    flash = until(lambda: browser.run("var f = document.querySelector('.flash');"
                                      "return f && f.textContent;"),
                  30, "the pin's result on the page")
    assert flash.startswith("pin reach: ") and show(env)["version"] == 1, flash
    status_text = as_(env, "v1", "--json", "skills").stdout
    assert json.loads(status_text.splitlines()[-1])["pinned"] is True
    # A form without the page's CSRF value is refused even with the cookie.
    cookie = browser._session("GET", "/cookie/attractor_token")["value"]
    status, body = http(f"{operator.url}/skills/{SKILL}/unpin", "POST", "csrf=forged",
                        {"Cookie": f"attractor_token={cookie}",
                         "Content-Type": "application/x-www-form-urlencoded"})
    assert status == 403 and "csrf" in body
    assert show(env)["version"] == 1

    # A note with a script from the bus is text: shown as written, never run.
    note = "<script>window.__xss = 1;</script><img src=x onerror=\"window.__xss = 2\">"
    status, body = http(f"{operator.url}/api/skills/{SKILL}/note", "POST",
                        urllib.parse.urlencode({"version": 1, "text": note}),
                        {"Authorization": f"Bearer {operator.token}",
                         "Content-Type": "application/x-www-form-urlencoded"})
    assert status == 200 and json.loads(body)["note"] == note
    browser.get(f"{viewer.url}/skills/{SKILL}/versions/1")
    assert browser.run("return document.getElementById('note').textContent;") == note
    assert browser.run("return typeof window.__xss;") == "undefined"
    assert browser.run("return document.querySelectorAll('main script, main img').length;") == 0


def test_api_is_the_clis_json(setup):
    env = setup
    url = env["viewer"].url
    for path, args in ((f"/api/skills/{SKILL}/versions", ["versions", SKILL]),
                       (f"/api/skills/{SKILL}/batches", ["batches", SKILL]),
                       ("/api/skills", ["skills"])):
        status, body = http(url + path)
        assert status == 200, body
        lines = [json.loads(l) for l in as_(env, "v1", "--json", *args).stdout.splitlines()
                 if l.startswith("{")]
        api = json.loads(body)
        for record in api + lines:  # what changes between two reads
            record.pop("queue_depth", None)
        assert api == lines, path
    status, body = http(f"{url}/api/skills/{SKILL}/diff?a=1&b=2")
    cli = json.loads(as_(env, "v1", "--json", "diff", SKILL, "1", "2").stdout.splitlines()[-1])
    assert status == 200 and json.loads(body) == cli


def test_bad_requests_get_their_reason(setup):
    url = setup["viewer"].url
    status, body = http(f"{url}/skills/nosuch")
    assert status == 404 and "no such skill" in body and "nosuch" in body
    status, body = http(f"{url}/api/skills/{SKILL}/versions/99")
    assert status == 404 and "version = 99" in json.loads(body)["error"]
    status, body = http(f"{url}/api/skills/{SKILL}/diff?a=1&b=x")
    assert status == 400 and "b = \"x\"" in json.loads(body)["error"]
    status, body = http(f"{url}/no/such/page")
    assert status == 404 and "no such page" in body
    status, _ = http(f"{url}/skills/{SKILL}/pin", "POST", "x" * (200 * 1024),
                     {"Content-Type": "application/x-www-form-urlencoded"})
    assert status == 413
    op = setup["operator"]
    status, body = http(f"{op.url}/api/skills/{SKILL}/pin", "POST", "version=abc",
                        {"Authorization": f"Bearer {op.token}",
                         "Content-Type": "application/x-www-form-urlencoded"})
    assert status == 400 and "version = \"abc\"" in json.loads(body)["error"]
    status, body = http(f"{op.url}/api/skills/{SKILL}/fly", "POST", "",
                        {"Authorization": f"Bearer {op.token}"})
    assert status == 404 and "unknown" in json.loads(body)["error"]
    # The program still answers after all of that.
    assert http(f"{url}/api/skills")[0] == 200
