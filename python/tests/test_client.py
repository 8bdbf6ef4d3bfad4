"""attractor.Client against a real attractord on loopback: a submit from Python is learned and
Python receives the new version from subscribe; the operator's verbs; every refusal."""

import numpy as np
import pytest

import attractor
from conftest import Domain, motion


def test_submit_is_learned_and_subscribe_receives_each_version(client):
    first = client.submit("reach", motion(n_demos=2, seed=5), batch_id="py-1")
    assert first["status"] == "accepted" and first["robot"].startswith("python-")
    assert first["outcome"]["status"] == "learned" and first["outcome"]["active"]
    assert first["outcome"]["version"] == 1
    versions = client.subscribe("reach", timeout=60)
    latched = next(versions)
    assert latched.version == 1 and latched.skill == "reach" and latched.stable
    second = client.submit("reach", motion(n_demos=1, seed=8), batch_id="py-2")
    assert second["outcome"]["status"] == "learned"
    newer = next(versions)
    assert newer.version == second["outcome"]["version"] == 2
    fetched = client.model("reach")
    np.testing.assert_array_equal(fetched.A, newer.A)
    points = np.random.default_rng(0).uniform(-100, 100, (100, 2))
    np.testing.assert_array_equal(fetched.evaluate(points), newer.evaluate(points))
    # The same batch id again is the same batch: a duplicate, nothing learned.
    again = client.submit("reach", motion(n_demos=1, seed=8), batch_id="py-2")
    assert again["status"] in ("duplicate", "accepted") and again["sequence"] == 1
    assert [v["version"] for v in client.versions("reach")] == [1, 2]
    ids = [b["batch_id"] for b in client.batches("reach")]
    assert len(ids) == 2 and ids == sorted(ids)
    assert any(s["skill"] == "reach" for s in client.skills())
    assert versions.next(timeout=0.5) is None  # nothing new


def test_a_batch_in_other_units_is_held_until_approved(client):
    client.submit("hold", motion(n_demos=2, seed=5), batch_id="h-1")
    metres = motion(n_demos=2, seed=7, scale=0.1)
    held = client.submit("hold", metres, batch_id="h-2")
    assert held["outcome"]["status"] == "held" and not held["outcome"]["active"]
    assert "other units" in held["outcome"]["reason"]
    candidate = held["outcome"]["version"]
    assert client.model("hold").version == 1, "controllers keep the active version"
    approved = client.approve("hold", candidate)
    assert approved["version"] == candidate
    assert client.model("hold").version == candidate
    first, second = [b["batch_id"] for b in client.batches("hold")]
    excluded = client.exclude("hold", [second])
    assert client.show("hold", excluded["version"])["lineage"] == [first]


def test_operator_verbs(client):
    client.submit("verbs", motion(n_demos=2, seed=5), batch_id="v-1")
    client.submit("verbs", motion(n_demos=1, seed=6), batch_id="v-2")
    client.pin("verbs", 1)
    assert client.model("verbs").version == 1
    client.unpin("verbs")
    assert client.model("verbs").version == 2
    client.tag("verbs", 2, "good")
    client.note("verbs", 2, "from Python")
    shown = client.show("verbs", 2)
    assert "good" in shown["tags"]
    imported = client.import_model("verbs", attractor.fit(motion(n_demos=2, seed=5), seed=1))
    assert imported["version"] == 3
    with pytest.raises(attractor.InvalidArgument, match="yes=True"):
        client.delete("verbs")
    client.delete("verbs", yes=True)
    with pytest.raises(attractor.NotFound):
        client.versions("verbs")


def test_refusals(client, daemon):
    with pytest.raises(attractor.NotFound) as raised:
        client.versions("no-such-skill")
    assert raised.value.status == "not_found" and isinstance(raised.value, LookupError)
    with pytest.raises(attractor.InvalidArgument, match="skill"):
        client.versions("bad name!")
    client.submit("elsewhere", motion(n_demos=2, seed=5), batch_id="e-1")
    moved = attractor.Demonstrations.from_arrays([p + 500.0 for p in motion(seed=5).positions],
                                                 times=0.01)
    with pytest.raises(attractor.BatchRejected, match="attractor"):
        client.submit("elsewhere", moved)
    with pytest.raises(attractor.InvalidArgument, match="batch_id"):
        client.submit("elsewhere", motion(), batch_id="has space")
    with pytest.raises(attractor.InvalidArgument, match="batch_ids"):
        client.exclude("elsewhere", [])
    with pytest.raises(attractor.InvalidArgument, match="domain = 300"):
        attractor.Client(300)
    lonely = attractor.Client(Domain.take(), timeout=1.0)
    with pytest.raises(attractor.NoAnswerError) as raised:
        lonely.status()
    assert isinstance(raised.value, TimeoutError) and "no reply" in str(raised.value)
    assert "running" in daemon.text() or daemon.process.poll() is None


def test_the_daemon_learns_a_motion_with_a_still_axis(daemon):
    """A planar motion recorded in 3-D (z constant at 250, vz = 0): learned, then updated, each
    version stable in 3-D and holding z at 250."""
    client = attractor.Client(daemon.domain, timeout=60)
    planar = motion(n_demos=3, seed=9)
    spatial = attractor.Demonstrations.from_arrays(
        [np.column_stack([p, np.full(len(p), 250.0)]) for p in planar.positions],
        velocities=[np.column_stack([v, np.zeros(len(v))]) for v in planar.velocities],
        times=planar.times)
    first = client.submit("table", spatial.select([0, 1]))
    assert first["outcome"]["status"] == "learned", first
    again = client.submit("table", spatial)
    assert again["outcome"]["status"] == "learned", again
    model = client.model("table")
    assert model.M == 3 and model.stable and model.attractor[2] == 250.0
    xdot = model.evaluate(np.array([-50.0, 20.0, 260.0]))
    assert xdot[2] < 0.0  # back down to the plane
