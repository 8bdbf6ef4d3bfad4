"""What the Python tests share: the programs under test, the data sets, synthetic motions, a DDS
domain of their own and a real attractord on loopback.

ctest runs each test file with PYTHONPATH at the build's python/ folder and ATTRACTORD,
ATTRACTORCTL and CYCLONEDDS_URI set (python/CMakeLists.txt). Data sets come from
ATTRACTOR_DATASETS (default ../shared/datasets beside the repository); tests that need them
skip with the reason shown when the folder is absent (.ci/run requires it).
"""

import fcntl
import json
import os
import pathlib
import signal
import subprocess
import sys

import numpy as np
import pytest

import attractor

ROOT = pathlib.Path(__file__).resolve().parents[2]


def program(name):
    path = os.environ.get(name.upper())
    if not path or not os.access(path, os.X_OK):
        pytest.fail(f"{name.upper()} is not set to the built {name} (run through ctest)")
    return path


def datasets():
    """The data-set folder, or a visible skip when it is absent."""
    folder = pathlib.Path(os.environ.get("ATTRACTOR_DATASETS", ROOT.parent / "shared" / "datasets"))
    if not (folder / "lasa").is_dir():
        pytest.skip(f"data sets not found at {folder} (set ATTRACTOR_DATASETS)")
    return folder


def lasa(name):
    return datasets() / "lasa" / f"{name}.csv"


def ctl(*args, check=True, timeout=600):
    """attractorctl with args; its JSON lines parsed when --json is among them."""
    run = subprocess.run([program("attractorctl"), *map(str, args)], capture_output=True, text=True,
                         timeout=timeout)
    if check and run.returncode != 0:
        raise AssertionError(f"attractorctl {' '.join(map(str, args))} exited {run.returncode}:\n"
                             f"{run.stdout}\n{run.stderr}")
    return run


def ctl_json(*args, **kwargs):
    run = ctl("--json", *args, **kwargs)
    lines = [json.loads(line) for line in run.stdout.splitlines() if line.startswith("{")]
    assert len(lines) == 1, run.stdout
    return lines[0]


def motion(n_demos=3, samples=200, seed=5, scale=100.0, dt=0.01, dim=2):
    """Demonstrations of one curved motion to the origin (an arc that turns as it comes in),
    the same shape at every seed with small differences between demos; in `scale` units."""
    rng = np.random.default_rng(seed)
    positions, times = [], []
    for d in range(n_demos):
        s = np.linspace(0.0, 1.0, samples)
        angle = (1.0 - s) * (np.pi * 0.9 + 0.1 * rng.standard_normal())
        radius = (1.0 - s) ** 1.3 * (1.0 + 0.05 * d)
        xy = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
        if dim == 3:
            xy = np.concatenate([xy, 0.3 * (1.0 - s)[:, None] * (1 + 0.1 * d)], axis=1)
        positions.append(scale * xy)
        times.append(dt * np.arange(samples))
    return attractor.Demonstrations.from_arrays(positions, times=times)


def write_csv(demos, path, with_velocities=True):
    """The CLI's CSV layout: demo,t,x,y[,z],vx,vy[,vz] at full precision."""
    names = ["x", "y", "z"][: demos.M]
    header = ["demo", "t", *names] + ([f"v{n}" for n in names] if with_velocities else [])
    with open(path, "w") as out:
        out.write(",".join(header) + "\n")
        for ident, t, x, v in zip(demos.ids, demos.times, demos.positions, demos.velocities):
            for i in range(len(t)):
                row = [str(ident), repr(float(t[i]))] + [repr(float(c)) for c in x[i]]
                if with_velocities:
                    row += [repr(float(c)) for c in v[i]]
                out.write(",".join(row) + "\n")
    return path


class Domain:
    """A DDS domain id no other test process holds: the C++ tests' lock files
    (/tmp/attractor-test-domain-<id>.lock, tests/support/dds_env.hpp), held until exit."""

    _held = []

    @classmethod
    def take(cls):
        start = os.getpid() % 200
        for i in range(200):
            ident = 20 + (start + i) % 200
            if any(d == ident for d, _ in cls._held):
                continue
            handle = open(f"/tmp/attractor-test-domain-{ident}.lock", "a+")
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            cls._held.append((ident, handle))
            return ident
        pytest.fail("no free DDS test domain in 20..219")


class Daemon:
    """attractord on loopback with its own data folder and domain; stopped with SIGTERM."""

    def __init__(self, folder, domain, *extra):
        self.folder, self.domain = pathlib.Path(folder), domain
        self.log_path = self.folder / "attractord.log"
        self.log = open(self.log_path, "w")
        self.process = subprocess.Popen(
            [program("attractord"), "--data-dir", str(self.folder), "--domain", str(domain),
             "--daemon-id", f"py-{os.getpid()}-{domain}", "--log-level", "info", *extra],
            stdout=self.log, stderr=subprocess.STDOUT)

    def stop(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.log.close()

    def text(self):
        return self.log_path.read_text()


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    d = Daemon(tmp_path_factory.mktemp("attractord"), Domain.take())
    yield d
    d.stop()
    sys.stderr.write(f"--- attractord log (domain {d.domain}) ---\n{d.text()[-6000:]}\n")


@pytest.fixture(scope="module")
def client(daemon):
    c = attractor.Client(daemon.domain, timeout=60.0)
    c.status()  # waits (re-sending) until the daemon answers: it is up
    return c
