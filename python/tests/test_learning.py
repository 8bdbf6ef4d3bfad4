"""cluster, fit and incremental learning from Python give what attractorctl gives on the same data
and seed (K, labels, A_k to 1e-12, metrics), and refuse what the CLI refuses, with its rule."""

import json

import numpy as np
import pytest

import attractor
from conftest import ctl, ctl_json, lasa, motion, write_csv

TIGHT = dict(rtol=0, atol=1e-12)


def assert_same_model(a, b):
    assert (a.K, a.M, a.lyapunov) == (b.K, b.M, b.lyapunov)
    scale = max(1.0, np.abs(a.A).max())
    np.testing.assert_allclose(a.A, b.A, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(a.b, b.b, rtol=0, atol=1e-12 * max(1.0, np.abs(a.b).max()))
    np.testing.assert_allclose(a.priors, b.priors, **TIGHT)
    np.testing.assert_allclose(a.means, b.means, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.covariances, b.covariances, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.attractor, b.attractor, **TIGHT)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("learning")
    demos = motion(n_demos=3, seed=5)
    return demos, write_csv(demos, folder / "motion.csv"), folder


@pytest.mark.parametrize("variant", ["o1", "o3"])
def test_fit_equals_the_cli(data, variant):
    demos, csv, folder = data
    out = folder / f"cli-{variant}.json"
    report = ctl_json("fit", "--data", csv, "--variant", variant, "--seed", 3, "--out", out,
                      "--quiet")
    cli = attractor.load_model(out)
    model = attractor.fit(demos, variant, seed=3)
    assert_same_model(model, cli)
    assert model.summary["K"] == report["K"] and model.stable
    for key in ("rmse", "e_dot", "dtwd", "converged_fraction", "tolerance"):
        assert model.summary["train"][key] == pytest.approx(report["train"][key], rel=1e-12)
    # The file Python writes is the CLI's: eval reads it and gives Python's metrics.
    saved = folder / f"py-{variant}.pb"
    model.save(saved)
    evaluated = ctl_json("eval", "--model", saved, "--data", csv)
    mine = model.metrics(demos)
    for key in ("rmse", "e_dot", "dtwd", "converged_fraction", "max_final_distance",
                "tolerance"):
        assert mine[key] == pytest.approx(evaluated[key], rel=1e-12, abs=1e-12), key
    assert mine["tolerance_source"] == evaluated["tolerance_source"] == "model"
    assert mine["warnings"] == evaluated["warnings"]
    assert_same_model(attractor.load_model(saved), model)


def test_cluster_equals_the_cli(data):
    demos, csv, folder = data
    out = folder / "clustering.json"
    report = ctl_json("cluster", "--data", csv, "--seed", 2, "--out", out)
    clustering = attractor.cluster(demos, seed=2)
    assert clustering.K == report["K"] == clustering.summary["K"]
    written = json.loads(out.read_text())
    np.testing.assert_array_equal(clustering.labels, written["points"]["label"])
    np.testing.assert_array_equal(clustering.clustered, written["points"]["clustered"])
    np.testing.assert_allclose(clustering.priors,
                               [c["prior"] for c in report["mixture"]["components"]], **TIGHT)
    assert clustering.means.shape == (clustering.K, 2)
    assert clustering.covariances.shape == (clustering.K, 2, 2)
    # The CLI's options as keywords, with the CLI's defaults: an EM mixture of the same data.
    em = attractor.cluster(demos, method="em", seed=2)
    assert em.summary["method"] == "em"


def test_an_update_with_history_equals_the_clis_and_says_when_to_consolidate(data):
    demos, csv, folder = data
    first, second = demos.select([0, 1]), motion(n_demos=2, seed=9)
    base_csv, batch_csv = write_csv(first, folder / "hb.csv"), write_csv(second, folder / "hs.csv")
    ctl("fit", "--data", base_csv, "--seed", 1, "--out", folder / "hbase.pb", "--quiet")
    report = ctl_json("update", "--model", folder / "hbase.pb", "--data", batch_csv, "--history",
                      base_csv, "--seed", 1, "--out", folder / "hupdated.pb", "--quiet")
    learner = attractor.Learner(attractor.load_model(folder / "hbase.pb"))
    mine = learner.update(second, seed=1, history=first)
    assert mine["K_after"] == report["K_after"]
    assert mine["consolidation_due"] == report["consolidation_due"] == ""
    assert_same_model(learner.model, attractor.load_model(folder / "hupdated.pb"))
    with pytest.raises(attractor.InvalidArgument, match="history has dimension M = 3"):
        learner.update(second, history=motion(n_demos=1, seed=3, dim=3))


def test_incremental_update_equals_the_cli_and_resumes_from_its_state(data):
    demos, csv, folder = data
    first, second = demos.select([0, 1]), motion(n_demos=2, seed=9)
    base_csv, batch_csv = write_csv(first, folder / "base.csv"), write_csv(second, folder / "b.csv")
    ctl("fit", "--data", base_csv, "--seed", 1, "--out", folder / "base.pb", "--quiet")
    report = ctl_json("update", "--model", folder / "base.pb", "--data", batch_csv, "--seed", 1,
                      "--out", folder / "updated.pb", "--state-out", folder / "state.pb",
                      "--quiet")
    learner = attractor.Learner(attractor.load_model(folder / "base.pb"))
    mine = learner.update(second, seed=1)
    assert mine["K_after"] == report["K_after"] and mine["termination"] == "updated"
    cli = attractor.load_model(folder / "updated.pb")
    assert_same_model(learner.model, cli)
    assert learner.model.metrics(second)["e_dot"] == pytest.approx(
        cli.metrics(second)["e_dot"], rel=1e-12)
    assert learner.batches_seen == attractor.load_learner(folder / "state.pb").batches_seen == 2
    # Saved and resumed: the next batch gives what the learner kept in memory gives.
    learner.save(folder / "py-state.pb")
    resumed = attractor.load_learner(folder / "py-state.pb")
    from_cli = attractor.load_learner(folder / "state.pb")
    third = motion(n_demos=1, seed=11)
    learner.update(third, seed=1)
    resumed.update(third, seed=1)
    from_cli.update(third, seed=1)
    assert_same_model(resumed.model, learner.model)
    assert_same_model(from_cli.model, learner.model)


def test_rejections_say_the_clis_rule(data):
    demos, csv, folder = data
    run = ctl("fit", "--data", csv, "--relative-spacing", "0.7", "--out", folder / "x.pb",
              check=False)
    assert run.returncode != 0
    rule = run.stderr.split("--relative-spacing = 0.7", 1)[1].strip()
    with pytest.raises(attractor.InvalidArgument) as raised:
        attractor.fit(demos, relative_spacing=0.7)
    assert "relative_spacing = 0.7" in str(raised.value)
    assert rule.split("\n")[0] in str(raised.value)
    with pytest.raises(TypeError, match="relative_spacin'.*the clustering options are"):
        attractor.fit(demos, relative_spacin=0.01)
    with pytest.raises(attractor.InvalidArgument, match="o9"):
        attractor.fit(demos, "o9")
    with pytest.raises(attractor.InvalidArgument, match="attractor has shape"):
        attractor.fit(demos, attractor=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="demos has dimension M = 3"):
        attractor.Learner(attractor.fit(demos)).update(motion(dim=3))
    with pytest.raises(TypeError):
        attractor.fit("motion.csv")


def test_a_fit_that_runs_into_a_cap_raises_with_its_report_unless_best_effort(data):
    demos = data[0]
    with pytest.raises(attractor.FitError) as raised:
        attractor.fit(demos, max_seconds=1e-4)
    report = raised.value.report
    assert report["capped"] and "optimizer_time_limit" in [w["code"] for w in report["warnings"]]
    assert "best_effort=True" in str(raised.value)
    kept = attractor.fit(demos, max_seconds=1e-4, best_effort=True)
    assert kept.stable and kept.summary["capped"] and kept.summary["best_effort"]


def test_lasa_at_defaults_equals_the_cli(tmp_path):
    csv = lasa("Angle")
    report = ctl_json("fit", "--data", csv, "--out", tmp_path / "angle.pb", "--quiet")
    model = attractor.fit(attractor.load_demonstrations(csv))
    assert_same_model(model, attractor.load_model(tmp_path / "angle.pb"))
    assert model.summary["train"]["e_dot"] == pytest.approx(report["train"]["e_dot"], rel=1e-12)
