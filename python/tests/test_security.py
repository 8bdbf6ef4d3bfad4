"""The Python client under DDS Security, as attractorctl takes identities: a robot submits its
granted skill and not another, a viewer reads but cannot approve, an operator acts, and a client
that must be secured refuses to run open. Each identity runs in a process of its own (an identity
is process-wide, as attractorctl's --identity)."""

import json
import os
import subprocess
import sys

import pytest

import attractor
from conftest import ROOT, Daemon, Domain


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    ids = tmp_path_factory.mktemp("identities")
    subprocess.run([str(ROOT / "deploy/security/make-identities.sh"), str(ids), "--daemon", "d1",
                    "--robot", "r1:sec", "--operator", "op1", "--viewer", "v1"], check=True,
                   capture_output=True)
    daemon = Daemon(tmp_path_factory.mktemp("secured-daemon"), Domain.take(), "--identity",
                    str(ids / "d1"))
    yield ids, daemon
    daemon.stop()
    sys.stderr.write(f"--- secured attractord log ---\n{daemon.text()[-4000:]}\n")


def as_identity(ids, name, domain, body):
    """Runs `body` (Python, with `client` = attractor.Client(domain, identity)) in a process of
    its own and returns what it prints as JSON."""
    script = ("import json, sys, attractor\n"
              "sys.path.insert(0, %r)\n"
              "from conftest import motion\n"
              "client = attractor.Client(%d, %r, timeout=60)\n"
              "def refused(call):\n"
              "    try:\n"
              "        call()\n"
              "    except attractor.Error as e:\n"
              "        return [type(e).__name__, str(e)]\n"
              "    return None\n" % (os.path.dirname(__file__), domain, str(ids / name))) + body
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_roles_under_security(secured):
    ids, daemon = secured
    robot = as_identity(ids, "r1", daemon.domain, """
out = client.submit("sec", motion(n_demos=2, seed=5), batch_id="s-1")
other = refused(lambda: client.submit("other", motion(n_demos=2, seed=5)))
admin = refused(lambda: client.status())
print(json.dumps({"out": out, "other": other, "admin": admin,
                  "secured": client.profile["secured"]}))
""")
    assert robot["secured"] and robot["out"]["robot"] == "r1"
    assert robot["out"]["outcome"]["status"] == "learned"
    assert robot["other"][0] == "PermissionDenied" and "other" in robot["other"][1]
    assert robot["admin"][0] == "PermissionDenied" and "admin requests" in robot["admin"][1]

    viewer = as_identity(ids, "v1", daemon.domain, """
versions = client.versions("sec")
approve = refused(lambda: client.approve("sec", 1))
print(json.dumps({"versions": [v["version"] for v in versions], "approve": approve,
                  "K": client.model("sec").K}))
""")
    assert viewer["versions"] == [1] and viewer["K"] >= 1
    assert viewer["approve"][0] == "PermissionDenied"

    operator = as_identity(ids, "op1", daemon.domain, """
print(json.dumps({"tag": client.tag("sec", 1, "checked")["version"],
                  "shown": client.show("sec", 1)["tags"]}))
""")
    assert operator == {"tag": 1, "shown": ["checked"]}


def test_a_client_that_must_be_secured_refuses_the_plain_profile():
    run = subprocess.run([sys.executable, "-c",
                          "import attractor\n"
                          "try:\n"
                          "    attractor.Client(%d, require_security=True, timeout=1)\n"
                          "except attractor.CredentialError as e:\n"
                          "    print('refused:', e)\n" % Domain.take()],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.startswith("refused:"), run.stdout + run.stderr
    assert "require_security" in run.stdout
