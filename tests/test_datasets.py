"""Recorded data sets (bodyschema/datasets.py), in process: which columns are joints, the exact
one-line messages for bad rows, the gravity-sag proxy against a closed form, and the
``bodyschema-dataset`` command's files against the robot they were written from."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bodyschema import robots, urdf
from bodyschema.datasets import main, read_dataset

DATA = Path(__file__).parent / "data"


def _table(path: Path, columns: dict) -> Path:
    pd.DataFrame(columns).to_csv(path, index=False)
    return path


def _rows(n: int = 5) -> dict:
    rng = np.random.default_rng(0)
    return {"x": rng.normal(size=n), "y": rng.normal(size=n), "z": rng.normal(size=n),
            "q1": np.linspace(0.1, 0.5, n), "q2": np.linspace(-0.5, -0.1, n)}  # fmt: skip


def test_joint_angles_beyond_4_pi_are_refused_as_wrong_units(tmp_path):
    rows = _rows(2)
    np.testing.assert_allclose(read_dataset(_table(tmp_path / "ok.csv", dict(rows, q1=[12.5, -12.5])), 2).theta[:, 0],
                               [12.5, -12.5])  # fmt: skip  # just inside 4π = 12.566
    with pytest.raises(ValueError, match=r"line 3, column 'q1': value '-12.6' is out of range in rad \(\|q\| must be <= 4π\)"):
        read_dataset(_table(tmp_path / "far.csv", dict(rows, q1=[0.0, -12.6])), 2)


def test_joint_columns_are_q1_to_qn_in_number_order_wherever_they_stand(tmp_path):
    rows = _rows()
    # q2 before q1 and after the measurements: the chain order is the number, not the column order
    path = _table(tmp_path / "d.csv", {"q2": rows["q2"], "x": rows["x"], "y": rows["y"], "z": rows["z"], "q1": rows["q1"]})
    data = read_dataset(path, 2)
    np.testing.assert_array_equal(data.theta, np.column_stack([rows["q1"], rows["q2"]]))
    np.testing.assert_array_equal(data.y, np.column_stack([rows["x"], rows["y"], rows["z"]]))
    np.testing.assert_array_equal(data.lines, [2, 3, 4, 5, 6])
    # q10 sorts after q9, not after q1
    many = {"x": [0.0], "y": [0.0], "z": [0.0], **{f"q{i}": [i / 100] for i in (10, 1, 2, 3, 4, 5, 6, 7, 8, 9)}}
    np.testing.assert_allclose(read_dataset(_table(tmp_path / "m.csv", many), 10).theta, [np.arange(1, 11) / 100])
    # the robot's own joint names when there are no q columns
    named = _table(tmp_path / "n.csv", {"elbow": rows["q2"], "shoulder": rows["q1"], "x": rows["x"], "y": rows["y"],
                                        "z": rows["z"]})  # fmt: skip
    np.testing.assert_array_equal(read_dataset(named, 2, joint_names=["shoulder", "elbow"]).theta, data.theta)
    with pytest.raises(ValueError, match=r"joint columns q1, q2 do not match the prior robot's 3 joints "
                                         r"\(expected q1 … q3\)$"):  # fmt: skip
        read_dataset(path, 3)
    with pytest.raises(ValueError, match=r"joint columns q2 do not match the prior robot's 2 joints"):
        read_dataset(_table(tmp_path / "q2.csv", {k: v for k, v in rows.items() if k != "q1"}), 2)


def test_bad_values_give_exact_one_line_messages(tmp_path):
    rows = _rows()
    text = pd.DataFrame(rows).astype(object)
    text.loc[2, "q1"] = "abc"
    with pytest.raises(ValueError) as err:
        read_dataset(_table(tmp_path / "t.csv", text), 2)
    assert str(err.value) == f"{tmp_path / 't.csv'}: line 4, column 'q1': value 'abc' is not a finite number"
    far = dict(rows, z=np.r_[rows["z"][:1], 250.0, rows["z"][2:]])
    with pytest.raises(ValueError) as err:
        read_dataset(_table(tmp_path / "f.csv", far), 2)
    assert str(err.value) == (f"{tmp_path / 'f.csv'}: line 3, column 'z': value '250.0' is out of range in "
                              "m (|x|,|y|,|z| must be <= 100 m; did you mean millimetres? set world.units=mm)")  # fmt: skip
    # the same value in millimetres is 0.25 m: read, in metres
    assert read_dataset(_table(tmp_path / "f.csv", far), 2, units="mm").y[1, 2] == pytest.approx(0.25, rel=1e-15)
    # with more than one bad row the message counts them and names the way to skip them
    two = dict(far, x=np.r_[np.nan, rows["x"][1:]])
    with pytest.raises(ValueError) as err:
        read_dataset(_table(tmp_path / "two.csv", two), 2)
    assert str(err.value) == (f"{tmp_path / 'two.csv'}: line 2, column 'x': value '' is not a finite number "
                              "(2 bad rows in all; world.skip_bad_rows=true skips them)")  # fmt: skip


def test_skipping_bad_rows_warns_with_the_first_problem(tmp_path, capsys):
    rows = _rows()
    rows["x"] = np.r_[rows["x"][:3], np.inf, rows["x"][4:]]
    data = read_dataset(_table(tmp_path / "s.csv", rows), 2, skip_bad_rows=True)
    assert data.lines.tolist() == [2, 3, 4, 6] and len(data) == 4
    assert capsys.readouterr().err.strip() == (f"warning: {tmp_path / 's.csv'}: skipped 1 of 5 rows with bad values "
                                               "(first: line 5, column 'x': value 'inf' is not a finite number)")  # fmt: skip
    rows["x"] = np.full(5, np.nan)
    with pytest.raises(ValueError, match="every row has a bad value"):
        read_dataset(_table(tmp_path / "all.csv", rows), 2, skip_bad_rows=True)


def test_bodyschema_dataset_writes_rows_of_the_robot_it_names(tmp_path, capsys):
    """From a URDF without --marker the marker is the tip link's origin; rows are the truth plus the noise
    asked for (σ = 1 mm, so every residual is below 5 mm), the prior is perturbed and written too."""
    main(["--robot", str(DATA / "two_link.urdf"), "--base-link", "base", "--tip-link", "fore", "--rows", "40",
          "--sensor-var-m2", "1e-6", "--out", str(tmp_path / "d.csv"), "--truth-out", str(tmp_path / "truth.yaml"),
          "--prior-out", str(tmp_path / "prior.yaml")])  # fmt: skip
    assert capsys.readouterr().out.split() == [str(tmp_path / n) for n in ("d.csv", "truth.yaml", "prior.yaml")]
    truth = urdf.from_urdf(DATA / "two_link.urdf", "base", "fore")
    np.testing.assert_allclose(robots.from_yaml(tmp_path / "truth.yaml").chain.params(), truth.chain.params(), atol=1e-12)
    data = read_dataset(tmp_path / "d.csv", 2)
    residual = np.linalg.norm(data.y - truth.chain.forward(data.theta), axis=1)
    assert len(data) == 40 and 0.5e-3 < np.sqrt(np.mean(residual**2) / 3) < 1.5e-3 and residual.max() < 5e-3
    prior = robots.from_yaml(tmp_path / "prior.yaml").chain
    assert 1e-3 < np.abs(prior.params() - truth.chain.params()).max() < 0.2


def test_a_recorded_world_judges_on_held_out_rows_and_reports_the_used_rows_residual():
    """pred_* on the held-out rows, train_residual_m the mean residual of the rows used so far only."""
    from bodyschema.datasets import Dataset
    from bodyschema.observations import DatasetWorld

    robot = robots.load("baltazar4")
    rng = np.random.default_rng(0)
    theta = robot.sample(rng, 4)
    offsets = np.array([[0.001, 0, 0], [0, 0.002, 0], [0, 0, 0.5], [0.003, 0.004, 0]])  # row 2 is never used
    train = Dataset(theta, robot.chain.forward(theta) + offsets, np.arange(2, 6), "train")
    held_theta = robot.sample(rng, 3)
    held = Dataset(held_theta, robot.chain.forward(held_theta) + [[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.06]],
                   np.arange(6, 9), "held")  # fmt: skip
    world = DatasetWorld(train, held)
    assert world.evaluate(robot.chain)["train_residual_m"] is None  # nothing used yet
    np.testing.assert_array_equal(world.take(0)[0], theta[0])
    np.testing.assert_array_equal(world.take(0)[0], theta[1])  # the next remaining row
    np.testing.assert_array_equal(world.take(1)[0], theta[3])  # rows 0, 1 gone: index 1 of [2, 3] is row 3
    out = world.evaluate(robot.chain)
    assert out["train_residual_m"] == pytest.approx((0.001 + 0.002 + 0.005) / 3, abs=1e-12)
    assert out["pred_err_m"] == pytest.approx(0.03, abs=1e-12)
    assert out["pred_median_m"] == pytest.approx(0.02, abs=1e-12) and out["pred_max_m"] == pytest.approx(0.06, abs=1e-12)
    np.testing.assert_array_equal(world.candidates(), theta[[2]])


def test_the_held_out_split_is_disjoint_covering_sorted_and_seeded():
    from bodyschema.datasets import Dataset

    n = 50
    data = Dataset(np.arange(n, dtype=float)[:, None], np.zeros((n, 3)), np.arange(n) + 2, "d.csv")
    train, test = data.split(0.2, np.random.default_rng(3))
    assert (len(train), len(test)) == (40, 10)
    lines = np.r_[train.lines, test.lines]
    assert sorted(lines) == list(range(2, n + 2)) and len(set(lines)) == n  # every row once
    assert np.all(np.diff(train.lines) > 0) and np.all(np.diff(test.lines) > 0)  # file order kept
    np.testing.assert_array_equal(train.theta[:, 0], train.lines - 2)  # rows travel with their lines
    again = data.split(0.2, np.random.default_rng(3))[1]
    np.testing.assert_array_equal(again.lines, test.lines)
    assert not np.array_equal(data.split(0.2, np.random.default_rng(4))[1].lines, test.lines)
    assert len(Dataset(data.theta[:3], data.y[:3], data.lines[:3], "d.csv").split(0.01, np.random.default_rng(0))[1]) == 1
    for fraction in (0.0, 1.0):
        with pytest.raises(ValueError, match=rf"world.test_fraction must be in \(0, 1\), got {fraction}"):
            data.split(fraction, np.random.default_rng(0))
    with pytest.raises(ValueError, match="d.csv: 2 rows leave none for training at test_fraction 0.9"):
        Dataset(data.theta[:2], data.y[:2], data.lines[:2], "d.csv").split(0.9, np.random.default_rng(0))


def test_a_sagging_arm_records_the_commanded_angles_of_deflected_measurements(tmp_path, capsys):
    """--compliance-deg (and its earlier name --gravity-deflection-deg): the file holds the commanded θ in
    the chain's q1..qn columns, the marker is where the bending truth (written by --truth-out, with its
    compliance) puts it; each joint sags by at most the angle asked for, the arm ends lower."""
    for option in ("--compliance-deg", "--gravity-deflection-deg"):
        out, truth_out = tmp_path / f"d{option}.csv", tmp_path / f"t{option}.yaml"
        main(["--robot", "baltazar4", "--rows", "200", "--sensor-var-m2", "1e-16", option, "0.5", "--out", str(out),
              "--truth-out", str(truth_out)])  # fmt: skip
        data = read_dataset(out, 4)
        truth = robots.from_yaml(truth_out)
        assert truth.chain.compliance is not None
        np.testing.assert_allclose(data.y, truth.chain.forward(data.theta)[:, 0], atol=1e-6)  # σ = 1e-8 m
        rigid = robots.load("baltazar4")
        sag = np.degrees(truth.chain.compliance.joint_coeffs * robots.peak_moments(truth)[:, 0])
        assert np.all(sag <= 0.5 + 1e-9) and sag.max() == pytest.approx(0.5)  # no spread: every loaded joint's peak
        moved = np.linalg.norm(data.y - rigid.chain.forward(data.theta), axis=1)
        assert 1e-3 < moved.mean() < 1e-2  # millimetres
        assert np.mean(data.y[:, 2] - rigid.chain.forward(data.theta)[:, 2]) < 0
    capsys.readouterr()


@pytest.mark.parametrize("args, message", [
    (["--rows", "0"], "--rows must be >= 1, got 0"),
    (["--build-error-deg", "-1"], "--build-error-deg and --build-error-m must be >= 0"),
    (["--gravity-deflection-deg", "-0.5"], "--compliance-deg must be in [0, 10] degrees (small deflections), got -0.5"),
    (["--tilt-deg", "50", "0"], "--tilt-deg must be two angles within ±45 degrees, got [50.0, 0.0]"),
    (["--sensor", "stereo", "--robot", "baltazar4"], None),  # fine: stereo pixels are recorded
    (["--build-error-deg", "2", "--build-error-m", "0.01"], None),  # fine: an arm built off its drawing
])  # fmt: skip
def test_bodyschema_dataset_refuses_bad_arguments_in_one_line(tmp_path, capsys, args, message):
    argv = ["--robot", "baltazar", "--rows", "5", *args, "--out", str(tmp_path / "x.csv")]
    if message is None:
        main([*argv, "--truth-out", str(tmp_path / "truth.yaml")])
        columns = list(pd.read_csv(tmp_path / "x.csv").columns)
        drawn = robots.load("baltazar4" if "stereo" in args else "baltazar")
        thetas = drawn.sample(np.random.default_rng(0), 50)
        moved = np.linalg.norm(robots.from_yaml(tmp_path / "truth.yaml").chain.forward(thetas)
                               - drawn.chain.forward(thetas), axis=1).max()  # fmt: skip
        if "stereo" in args:
            assert columns[-4:] == ["u1", "v1", "u2", "v2"] and moved < 1e-12
        else:  # 2° and 1 cm per coordinate, over six joints: millimetres to centimetres at the hand
            assert columns[-3:] == ["x", "y", "z"] and 2e-3 < moved < 0.1
        return
    with pytest.raises(SystemExit) as code:
        main(argv)
    assert code.value.code == 2 and capsys.readouterr().err.strip() == f"bodyschema-dataset: error: {message}"


def test_bodyschema_dataset_defaults_to_the_simulations_one_centimetre(tmp_path):
    main(["--robot", "baltazar4", "--rows", "300", "--out", str(tmp_path / "d.csv"), "--truth-out",
          str(tmp_path / "truth.yaml")])  # fmt: skip
    truth = robots.from_yaml(tmp_path / "truth.yaml")
    data = read_dataset(tmp_path / "d.csv", 4)
    sd = float(np.sqrt(np.mean((data.y - truth.chain.forward(data.theta)) ** 2)))
    assert 0.009 < sd < 0.011  # σ² = 1e-4 m² (noise=sim): measured 0.0100
