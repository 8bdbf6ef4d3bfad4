"""attractor.plot: files as attractorctl plot draws them, and matplotlib axes with the same
elements."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

import attractor  # noqa: E402
from conftest import ctl, motion, write_csv  # noqa: E402


@pytest.fixture(scope="module")
def fitted():
    demos = motion(n_demos=3, seed=5)
    return demos, attractor.fit(demos, seed=1)


def test_a_file_is_the_clis_figure(fitted, tmp_path):
    demos, model = fitted
    model.save(tmp_path / "m.pb")
    csv = write_csv(demos, tmp_path / "d.csv")
    mine = attractor.plot(model, demos, path=tmp_path / "py.png", title="motion, O3")
    assert mine == tmp_path / "py.png"
    ctl("plot", "--model", tmp_path / "m.pb", "--data", csv, "--title", "motion, O3", "--out",
        tmp_path / "cli.png")
    png = (tmp_path / "py.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert png == (tmp_path / "cli.png").read_bytes()
    attractor.plot(model, path=tmp_path / "alone.svg")
    assert (tmp_path / "alone.svg").read_text().lstrip().startswith("<?xml")


def test_axes_get_streamlines_ellipses_demos_and_reproductions(fitted):
    demos, model = fitted
    fig, ax = plt.subplots()
    assert attractor.plot(model, demos, ax=ax) is ax
    ellipses = [p for p in ax.patches if isinstance(p, Ellipse)]
    assert len(ellipses) == model.K
    np.testing.assert_allclose(sorted(e.center[0] for e in ellipses),
                               sorted(model.means[:, 0]), rtol=1e-12)
    labels = [line.get_label() for line in ax.get_lines()]
    assert "demonstrations" in labels and "reproductions" in labels and "attractor x*" in labels
    reproductions = [line for line in ax.get_lines() if line.get_color() == "#d62728"]
    assert len(reproductions) == len(demos)
    for line in reproductions:  # each ends at x*, within the model's tolerance
        end = np.array([line.get_xdata()[-1], line.get_ydata()[-1]])
        assert np.linalg.norm(end - model.attractor) <= model.tolerance
    assert ax.collections, "streamlines and the speed map are drawn"
    plt.close(fig)


def test_clusterings_and_3d_models_draw_too(tmp_path):
    demos = motion(n_demos=2, seed=3, dim=3)
    clustering = attractor.cluster(demos, seed=1)
    fig, (a, b) = plt.subplots(1, 2)
    attractor.plot(clustering, ax=a, dims=(0, 2))
    assert len([p for p in a.patches if isinstance(p, Ellipse)]) == clustering.K
    model = attractor.fit(demos, seed=1)
    attractor.plot(model, demos, ax=b, dims=(1, 2), path=tmp_path / "m3.png")
    assert (tmp_path / "m3.png").stat().st_size > 1000
    attractor.plot(clustering, path=tmp_path / "c.svg")
    plt.close(fig)


def test_bad_calls_are_refused(fitted):
    demos, model = fitted
    with pytest.raises(attractor.InvalidArgument, match="give path"):
        attractor.plot(model)
    with pytest.raises(TypeError, match="attractor.Model"):
        attractor.plot("model.pb", path="x.png")
    fig, ax = plt.subplots()
    with pytest.raises(attractor.InvalidArgument, match="dims"):
        attractor.plot(model, ax=ax, dims=(0, 2))
    with pytest.raises(attractor.InvalidArgument, match="extension"):
        attractor.plot(model, path="figure.jpg")
    with pytest.raises(attractor.InvalidArgument, match="demos has dimension"):
        attractor.plot(model, motion(dim=3), path="x.png")
    plt.close(fig)
