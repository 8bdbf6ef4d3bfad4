"""Model: its parameters as arrays, evaluation in C++ (one point or many), reproductions, files,
and the rule that an unstable model is never used."""

import json

import numpy as np
import pytest

import attractor
from conftest import ctl_json, motion, write_csv


@pytest.fixture(scope="module")
def fitted():
    demos = motion(n_demos=3, seed=5)
    return demos, attractor.fit(demos, seed=1)


def reference_f(model, x):
    """f(x) from the arrays alone (numpy, in the log domain): what evaluate must give."""
    k, m = model.K, model.M
    logs = np.empty(k)
    for i in range(k):
        d = x - model.means[i]
        cov = model.covariances[i]
        logs[i] = (np.log(model.priors[i]) - 0.5 * np.linalg.slogdet(cov)[1]
                   - 0.5 * d @ np.linalg.solve(cov, d))
    gamma = np.exp(logs - logs.max())
    gamma /= gamma.sum()
    return sum(gamma[i] * (model.A[i] @ x + model.b[i]) for i in range(k)), gamma


def test_the_parameters_have_their_shapes(fitted):
    _, model = fitted
    k, m = model.K, model.M
    assert model.A.shape == (k, m, m) and model.b.shape == (k, m)
    assert model.means.shape == (k, m) and model.covariances.shape == (k, m, m)
    assert model.priors.shape == (k,) and model.P.shape == (m, m)
    assert model.priors.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(model.b, -np.einsum("kij,j->ki", model.A, model.attractor),
                               rtol=1e-12, atol=1e-9)
    assert model.stable and model.stability["worst"] < 0 and model.lyapunov == "pqlf"
    for a in model.A:  # A_k' P + P A_k negative definite
        assert np.linalg.eigvalsh(a.T @ model.P + model.P @ a).max() < 0


def test_evaluate_one_point_and_many_agree_with_the_formula(fitted):
    demos, model = fitted
    rng = np.random.default_rng(0)
    points = rng.uniform(-120, 120, size=(500, 2))
    many = model.evaluate(points)
    assert many.shape == (500, 2) and many.flags["C_CONTIGUOUS"]
    for x, v in zip(points[:50], many[:50]):
        f, gamma = reference_f(model, x)
        np.testing.assert_allclose(model.evaluate(x), v, rtol=0, atol=0)
        np.testing.assert_allclose(v, f, rtol=1e-9, atol=1e-9 * np.abs(f).max())
        np.testing.assert_allclose(model.gammas(x), gamma, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.gammas(points).sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(model.evaluate(model.attractor), 0.0, atol=1e-9)
    # Lists, int arrays and non-contiguous views are converted.
    np.testing.assert_allclose(model.evaluate(points.T.copy().T), many, rtol=0, atol=0)
    np.testing.assert_allclose(model.evaluate([[1, 2]]), model.evaluate(np.array([[1.0, 2.0]])))


@pytest.mark.parametrize("x, words", [
    (np.zeros(3), ["X has shape (3,)", "(M,) = (2,)"]),
    (np.zeros((4, 3)), ["X has shape (4, 3)", "(N, 2)"]),
    (np.zeros((2, 2, 2)), ["X has shape (2, 2, 2)"]),
    (np.array([[0.0, 1.0], [np.inf, 0.0]]), ["X[1, 0] = inf", "must be finite"]),
    ("abc", ["X", "not an array of numbers"]),
])
def test_evaluate_refuses_bad_points(fitted, x, words):
    _, model = fitted
    with pytest.raises(ValueError) as raised:
        model.evaluate(x)
    for w in words:
        assert w in str(raised.value)


def test_reproduce_arrives_within_the_models_tolerance(fitted):
    demos, model = fitted
    for x in demos.positions:
        path = model.reproduce(x[0] - x[-1] + model.attractor)
        assert path.shape[1] == 2 and path.shape[0] > 10
        assert np.linalg.norm(path[-1] - model.attractor) <= model.tolerance
    short = model.reproduce(demos.positions[0][0], dt=0.01, max_steps=5, integrator="euler")
    assert short.shape == (6, 2)
    with pytest.raises(attractor.InvalidArgument, match="integrator"):
        model.reproduce(demos.positions[0][0], integrator="rk5")
    with pytest.raises(attractor.InvalidArgument, match="x0 has shape"):
        model.reproduce([0.0, 0.0, 0.0])


def test_metrics_use_the_models_tolerance_and_warn_about_other_units(fitted):
    demos, model = fitted
    m = model.metrics(demos)
    assert m["converged_fraction"] == 1.0 and m["tolerance_source"] == "model"
    assert m["judged"] and m["K"] == model.K
    metres = attractor.Demonstrations.from_arrays([p / 1000 for p in demos.positions],
                                                  times=demos.times)
    far = model.metrics(metres)
    assert not far["judged"]
    assert "data_other_units" in [w["code"] for w in far["warnings"]]
    with pytest.raises(attractor.InvalidArgument, match="demos has dimension M = 3"):
        model.metrics(motion(dim=3))


def test_from_parameters_rebuilds_a_model_and_refuses_an_unstable_one(fitted, tmp_path):
    demos, model = fitted
    again = attractor.Model.from_parameters(model.priors, model.means, model.covariances,
                                            model.A, model.attractor, P=model.P,
                                            stability_margin=model.stability_margin)
    points = np.random.default_rng(1).uniform(-100, 100, size=(100, 2))
    np.testing.assert_array_equal(again.evaluate(points), model.evaluate(points))
    growing = np.array([np.eye(2)] * model.K)
    with pytest.raises(attractor.UnstableModelError, match="NOT STABLE"):
        attractor.Model.from_parameters(model.priors, model.means, model.covariances, growing,
                                        model.attractor)
    unstable = attractor.Model.from_parameters(model.priors, model.means, model.covariances,
                                               growing, model.attractor, require_stable=False)
    assert not unstable.stable
    for use in (lambda: unstable.evaluate([0.0, 0.0]), lambda: unstable.save(tmp_path / "u.pb"),
                lambda: unstable.reproduce([1.0, 1.0]), lambda: unstable.metrics(demos)):
        with pytest.raises(attractor.UnstableModelError):
            use()
    with pytest.raises(attractor.InvalidArgument, match="covariances"):
        attractor.Model.from_parameters(model.priors, model.means, model.covariances[:, :1],
                                        model.A, model.attractor)


def test_files_round_trip_and_an_unstable_file_is_refused(fitted, tmp_path):
    demos, model = fitted
    for name in ("m.pb", "m.json"):
        model.save(tmp_path / name)
        back = attractor.load_model(tmp_path / name)
        np.testing.assert_array_equal(back.A, model.A)
        assert back.train_metrics["e_dot"] == model.train_metrics["e_dot"]
    shown = ctl_json("show", "--model", tmp_path / "m.pb")
    assert shown["derived"]["K"] == model.K
    bad = json.loads(model.to_json())
    # Every A_k made +I (an unstable system), b_k = -A_k x* kept consistent.
    m = model.M
    bad["a"] = [{"rows": m, "cols": m, "data": list(np.eye(m).ravel())} for _ in bad["a"]]
    bad["b"] = [{"data": list(-model.attractor)} for _ in bad["b"]]
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(attractor.UnstableModelError, match="NOT STABLE"):
        attractor.load_model(tmp_path / "bad.json")
    assert not attractor.load_model(tmp_path / "bad.json", require_stable=False).stable
    with pytest.raises(FileNotFoundError):
        attractor.load_model(tmp_path / "absent.pb")
    (tmp_path / "m.txt").write_text("x")
    with pytest.raises(attractor.InvalidArgument, match="extension"):
        attractor.load_model(tmp_path / "m.txt")
    with pytest.raises(attractor.DataError):
        (tmp_path / "broken.json").write_text("{")
        attractor.load_model(tmp_path / "broken.json")


def test_the_cli_reads_what_python_writes(fitted, tmp_path):
    demos, model = fitted
    model.save(tmp_path / "m.pb")
    csv = write_csv(demos, tmp_path / "d.csv")
    cli = ctl_json("eval", "--model", tmp_path / "m.pb", "--data", csv)
    assert cli["e_dot"] == pytest.approx(model.metrics(demos)["e_dot"], rel=1e-12)
