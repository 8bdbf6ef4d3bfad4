"""Demonstrations from numpy and from the CLI's CSV files, and every rejection of bad input."""

import numpy as np
import pytest

import attractor
from conftest import lasa, motion, write_csv


def test_arrays_and_csv_give_the_same_demonstrations(tmp_path):
    demos = motion()
    again = attractor.load_demonstrations(write_csv(demos, tmp_path / "m.csv"))
    assert again.ids == demos.ids and again.M == 2 and len(again) == 3
    for a, b in zip(demos.positions, again.positions):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(demos.velocities, again.velocities):
        np.testing.assert_array_equal(a, b)


def test_velocities_are_the_clis_finite_differences(tmp_path):
    demos = motion()
    # The CSV without velocity columns: the CLI derives them; from_arrays without velocities too.
    derived = attractor.load_demonstrations(write_csv(demos, tmp_path / "p.csv", False))
    for a, b in zip(demos.velocities, derived.velocities):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    x, t = demos.positions[0], demos.times[0]
    inside = (x[2] - x[0]) / (t[2] - t[0])
    np.testing.assert_allclose(demos.velocities[0][1], inside, rtol=1e-12)
    np.testing.assert_allclose(demos.velocities[0][0], (x[1] - x[0]) / (t[1] - t[0]), rtol=1e-12)


def test_the_sampling_period_is_estimated_from_velocities_and_may_be_given():
    t = np.arange(50) * 0.02
    x = np.stack([np.cos(t), np.sin(2 * t)], axis=1)
    v = np.stack([-np.sin(t), 2 * np.cos(2 * t)], axis=1)
    demos = attractor.Demonstrations.from_arrays([x], [v])
    np.testing.assert_allclose(np.diff(demos.times[0]), 0.02, rtol=2e-3)
    given = attractor.Demonstrations.from_arrays([x], [v], times=0.02)
    np.testing.assert_allclose(given.times[0], t, rtol=0, atol=1e-12)
    # One (T, M) array is one trajectory; an (n, T, M) array is n.
    assert len(attractor.Demonstrations.from_arrays(x, times=0.02)) == 1
    assert len(attractor.Demonstrations.from_arrays(np.stack([x, x + 1]), times=0.02)) == 2


def test_select_subsample_and_the_data_figures():
    demos = motion(n_demos=4)
    assert demos.select([3, 1]).ids == [3, 1]
    assert demos.select("0-2").ids == [0, 1, 2]
    sub = demos.subsample(7)
    assert sub.positions[0].shape[0] == len(range(0, 200, 7)) + 1  # every 7th and the last
    np.testing.assert_array_equal(sub.positions[0][-1], demos.positions[0][-1])
    np.testing.assert_allclose(demos.attractor, np.mean([p[-1] for p in demos.positions], axis=0))
    assert demos.extent > 100.0


@pytest.mark.parametrize("positions, kwargs, words", [
    ([np.array([[0.0, 1.0], [np.nan, 2.0], [0.0, 0.0]])], {"times": 0.1},
     ["positions[0][1, 0] = nan", "must be finite"]),
    ([np.zeros((5, 2)), np.zeros((5, 3))], {"times": 0.1},
     ["positions[1] has shape (5, 3)", "M = 2"]),
    ([np.zeros(5)], {"times": 0.1}, ["positions[0] has shape (5,)", "2-D array"]),
    ([np.zeros((1, 2))], {"times": 0.1}, ["positions[0] has 1 sample", "at least 2"]),
    ([], {"times": 0.1}, ["positions = []", "at least one trajectory"]),
    ([np.zeros((5, 2))], {}, ["times: needed to derive the velocities"]),
    ([np.zeros((5, 2))], {"times": -1.0}, ["times = -1", "finite and > 0"]),
    ([np.zeros((5, 2))], {"times": [np.array([0.0, 1.0, 1.0, 2.0, 3.0])]},
     ["times[0][2] = 1", "greater than the sample before"]),
    ([np.zeros((5, 2))], {"times": [np.arange(4.0)]}, ["times[0] has shape (4,)", "5 entries"]),
    ([np.zeros((5, 2))], {"velocities": [np.zeros((4, 2))], "times": 0.1},
     ["velocities[0] has 4 samples", "positions[0] 5"]),
    ([np.zeros((5, 2))], {"velocities": [np.zeros((5, 2)), np.zeros((5, 2))], "times": 0.1},
     ["velocities: 2 trajectories for 1"]),
    ([[["a", "b"], ["c", "d"]]], {"times": 0.1}, ["positions[0]", "not an array of numbers"]),
    ([np.array([[0.0, 0.0], [1e25, 0.0]])], {"times": 1.0}, ["1e+25", "rescale"]),
])
def test_bad_arrays_raise_value_errors_naming_the_argument(positions, kwargs, words):
    with pytest.raises(ValueError) as raised:
        attractor.Demonstrations.from_arrays(positions, **kwargs)
    assert isinstance(raised.value, attractor.InvalidArgument)
    for w in words:
        assert w in str(raised.value)


def test_bad_files_raise_with_the_place_and_the_rule(tmp_path):
    with pytest.raises(FileNotFoundError):
        attractor.load_demonstrations(tmp_path / "absent.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("demo,t,x,y,vx,vy\n0,0,1,2,3,4\n0,0.1,1,oops,3,4\n")
    with pytest.raises(attractor.DataError) as raised:
        attractor.load_demonstrations(bad)
    assert "bad.csv:3" in str(raised.value) and isinstance(raised.value, ValueError)
    good = write_csv(motion(), tmp_path / "m.csv")
    with pytest.raises(attractor.InvalidArgument, match="demos: .*7"):
        attractor.load_demonstrations(good, demos=[7])
    with pytest.raises(attractor.InvalidArgument, match="subsample = 0"):
        attractor.load_demonstrations(good, subsample=0)


def test_a_lasa_motion_loads_as_the_cli_reads_it():
    demos = attractor.load_demonstrations(lasa("CShape"), demos="0-2")
    assert demos.ids == [0, 1, 2] and demos.M == 2 and demos.total_samples == 3000


def pose_stamped(stamp, x, y, z):
    """geometry_msgs/msg/PoseStamped in CDR (little-endian), as ROS 2 serializes it."""
    import struct
    frame = b"base_link\0"
    head = struct.pack("<4siI", b"\0\1\0\0", int(stamp), int(round((stamp % 1) * 1e9)))
    body = struct.pack("<I", len(frame)) + frame
    pad = (-(len(head) - 4 + len(body))) % 8
    return head + body + b"\0" * pad + struct.pack("<7d", x, y, z, 0, 0, 0, 1)


def test_a_ros2_bag_loads_with_the_clis_options(tmp_path):
    """A rosbag2 sqlite3 bag written here (tables topics and messages): one demonstration of
    PoseStamped samples, or two cut at a pause by split_gap; the bag options refused for CSV."""
    import sqlite3
    bag = tmp_path / "rec.db3"
    db = sqlite3.connect(bag)
    db.execute("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
               "serialization_format TEXT, offered_qos_profiles TEXT)")
    db.execute("CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, "
               "timestamp INTEGER, data BLOB)")
    db.execute("INSERT INTO topics VALUES (1, '/ee_pose', 'geometry_msgs/msg/PoseStamped', "
               "'cdr', '')")
    stamps = list(np.linspace(100.0, 101.0, 101)) + list(np.linspace(105.0, 106.0, 101))
    for i, t in enumerate(stamps):
        s = (t - 100.0) % 5.0
        db.execute("INSERT INTO messages(topic_id, timestamp, data) VALUES (1, ?, ?)",
                   (int(t * 1e9), pose_stamped(t, 1.0 - s, 2.0 * (1.0 - s) ** 2, 0.5 * s)))
    db.commit()
    db.close()
    one = attractor.load_demonstrations(bag)
    assert one.M == 3 and len(one.ids) == 1 and one.total_samples == 202
    two = attractor.load_demonstrations(bag, split_gap=1.0, smooth=0.05)
    assert two.ids == [0, 1] and two.times[1][0] == 0.0
    np.testing.assert_allclose(two.positions[1][10], [0.9, 2.0 * 0.9 ** 2, 0.05], atol=1e-9)
    np.testing.assert_allclose(two.velocities[0][50], [-1.0, -2.0, 0.5], atol=1e-6)
    with pytest.raises(attractor.InvalidArgument, match="--topic /nope: not in"):
        attractor.load_demonstrations(bag, topic="/nope")
    csv = write_csv(motion(), tmp_path / "m.csv")
    with pytest.raises(attractor.InvalidArgument, match="only for a ROS 2 bag"):
        attractor.load_demonstrations(csv, topic="/ee_pose")
