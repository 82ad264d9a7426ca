"""Config composition of every group option, and the console script end to end."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_module

from bodyschema.config import ConfigError, RunConfig, build_component
from bodyschema.estimators import Estimator
from bodyschema.runner import JOINT_COLUMNS, METRIC_COLUMNS, TIMING_COLUMNS, run
from bodyschema.selectors import Selector, build_selector

CONF = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ["robot", "estimator", "selector", "noise", "init", "camera", "world"]
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((CONF / g).glob("*.yaml"))]
SCRIPT = str(Path(sys.executable).with_name("bodyschema-run"))


def _compose(*overrides):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


@pytest.mark.parametrize("group, option", OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_every_group_option_composes_and_instantiates(group, option):
    overrides = [f"{group}={option}"]
    data = CONF.parent / "tests" / "data"
    if (group, option) == ("robot", "file"):
        overrides.append(f"robot.path={data / 'two_link.yaml'}")
    if (group, option) == ("robot", "urdf"):
        overrides += [f"robot.path={data / 'two_link.urdf'}", "robot.base_link=base", "robot.tip_link=fore",
                      "robot.marker=[0.25,0,0]"]  # fmt: skip
    if (group, option) == ("world", "dataset"):
        overrides.append("world.path=unused.csv")
    if (group, option) == ("world", "pybullet"):
        overrides.append("sensor=pixel")  # it renders camera images
    cfg = RunConfig.from_dictconfig(_compose(*overrides))
    assert isinstance(build_component(cfg.estimator, "estimator"), Estimator)
    assert isinstance(build_selector(cfg.selector), Selector)
    assert cfg.robot.load().n_joints >= 1
    assert cfg.noise.model().measurement_var_m2 > 0


@pytest.mark.parametrize(
    "override, message",
    [("steps=0", "steps must be a positive integer"), ("eval_every=-3", "eval_every must be a positive"),
     ("noise.measurement_var_m2=-1", "measurement_var_m2 must be > 0"), ("init.angle_deg=-5", "init.angle_deg"),
     ("init.mode=gauss", "init.mode 'gauss'"), ("steps=many", "steps")],
)  # fmt: skip
def test_bad_values_are_config_errors(override, message):
    with pytest.raises(ConfigError, match=message):
        RunConfig.from_dictconfig(_compose(override))


def test_plain_run_writes_all_files(tmp_path):
    cfg = RunConfig.from_dictconfig(_compose("steps=25", "eval_every=10", "n_heldout=50", "robot=baltazar4"))
    run(cfg, tmp_path)
    m = pd.read_csv(tmp_path / "metrics.csv")
    assert tuple(m.columns) == METRIC_COLUMNS
    assert m["step"].tolist() == [0, 10, 20, 25]
    assert (m["robot"] == "baltazar4").all() and (m["selector"] == "random").all()
    assert m["pred_err_m"].iloc[-1] < m["pred_err_m"].iloc[0]
    j = pd.read_csv(tmp_path / "joints.csv")
    assert tuple(j.columns) == JOINT_COLUMNS and len(j) == 4 * 4
    t = pd.read_csv(tmp_path / "timing.csv")
    assert tuple(t.columns) == TIMING_COLUMNS and t["step"].tolist() == list(range(1, 26))
    assert (t[["select_time_s", "update_time_s"]] > 0).all().all()
    # the values, not only the shapes: the last rows are the saved model's, judged against the truth
    from bodyschema import metrics, robots

    model, truth = robots.from_yaml(tmp_path / "model.yaml").chain, robots.load("baltazar4").chain
    last = j[j["step"] == 25]
    np.testing.assert_allclose(last[["axis_x", "axis_y", "axis_z"]].to_numpy(), model.axes, rtol=0, atol=1e-12)
    np.testing.assert_allclose(last[["point_x", "point_y", "point_z"]].to_numpy(), model.points, rtol=0, atol=1e-12)
    np.testing.assert_allclose(last["axis_err_deg"], metrics.joint_errors(truth, model).axis_err_deg, rtol=1e-9)
    final = m.iloc[-1]
    assert final["orient_err_deg"] == pytest.approx(metrics.relative_orientation_error_deg(truth, model), rel=1e-9)
    assert final["loc_err_m"] == pytest.approx(metrics.location_error_m(truth, model), rel=1e-9)
    assert final["marker_err_m"] == pytest.approx(metrics.marker_error_m(truth, model), rel=1e-9)


def _cli(tmp_path, *args):
    return subprocess.run([SCRIPT, *args], cwd=tmp_path, capture_output=True, text=True, timeout=300)


def test_console_script_is_deterministic_and_runs_from_any_directory(tmp_path):
    outs = []
    for name in ("a", "b"):
        res = _cli(tmp_path, "steps=12", "eval_every=4", "seed=7", f"hydra.run.dir={name}")
        assert res.returncode == 0, res.stderr
        assert res.stdout.strip().endswith(f"{name}/metrics.csv")
        outs.append(tmp_path / name)
    for fname in ("metrics.csv", "joints.csv", "model.yaml"):
        assert (outs[0] / fname).read_bytes() == (outs[1] / fname).read_bytes(), fname
    assert len(pd.read_csv(outs[0] / "metrics.csv")) == 4  # steps 0, 4, 8, 12
    other = _cli(tmp_path, "steps=12", "eval_every=4", "seed=8", "hydra.run.dir=c")
    assert (tmp_path / "c" / "metrics.csv").read_bytes() != (outs[0] / "metrics.csv").read_bytes(), other.stderr


@pytest.mark.parametrize(
    "args, message",
    [(["robot=file", "robot.path=nope.yaml"], "nope.yaml: cannot read robot file"),
     (["steps=0"], "steps must be a positive integer")],
)  # fmt: skip
def test_console_script_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    res = _cli(tmp_path, *args, "hydra.run.dir=out")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr


@pytest.mark.parametrize("args, name", [(["estimator=sgd", "estimator.learning_rate=1e300"], "SGD"),
                                        (["estimator=hersch", "estimator.step_length_m=1e308"], "Hersch")])  # fmt: skip
def test_a_diverging_learner_is_one_line_and_exit_3(tmp_path, args, name):
    """Exit code 3 is a numerical failure (README), apart from 2 for bad input; the rows written before it stay."""
    res = _cli(tmp_path, *args, "steps=5", "eval_every=1", "hydra.run.dir=out")
    assert res.returncode == 3, res.stderr
    assert res.stderr.strip() == f"bodyschema-run: error: estimator {name}: the estimate became non-finite"
    metrics = pd.read_csv(tmp_path / "out" / "metrics.csv")
    assert metrics["step"].iloc[0] == 0 and metrics["pred_err_m"].notna().all()


def test_a_finished_run_is_skipped_when_run_again_and_rerun_with_resume_false(tmp_path):
    first = _cli(tmp_path, "steps=3", "eval_every=3", "n_heldout=10", "hydra.run.dir=out")
    assert first.returncode == 0, first.stderr
    written = (tmp_path / "out" / "metrics.csv").stat().st_mtime_ns
    again = _cli(tmp_path, "steps=3", "eval_every=3", "n_heldout=10", "hydra.run.dir=out")
    assert again.returncode == 0 and again.stdout.strip() == f"{tmp_path / 'out' / 'metrics.csv'} (complete, skipped)"
    assert (tmp_path / "out" / "metrics.csv").stat().st_mtime_ns == written
    forced = _cli(tmp_path, "steps=3", "eval_every=3", "n_heldout=10", "resume=false", "hydra.run.dir=out")
    assert forced.returncode == 0 and "skipped" not in forced.stdout


def test_a_run_is_complete_only_for_exactly_its_own_config(tmp_path):
    from bodyschema.runner import is_complete

    # the run under test is the seed whose digest is the median of nine: other seeds' digests sort both
    # above and below it, so only equality counts (not an ordering)
    cfgs = sorted((RunConfig.from_dictconfig(_compose("steps=3", "eval_every=3", "n_heldout=10", "robot=baltazar4",
                                                      f"seed={s}")) for s in range(9)),
                  key=lambda c: c.config_digest())  # fmt: skip
    cfg, others = cfgs[4], cfgs[:4] + cfgs[5:]
    assert not is_complete(cfg, tmp_path)
    run(cfg, tmp_path)
    assert is_complete(cfg, tmp_path)
    assert min(o.config_digest() for o in others) < cfg.config_digest() < max(o.config_digest() for o in others)
    assert not any(is_complete(o, tmp_path) for o in others)


def test_final_message_names_the_final_errors_and_the_files(tmp_path):
    from bodyschema.runner import final_message

    columns = {"n_observed": [40], "final_orient_err_deg": [1.234], "final_loc_err_m": [0.004561],
               "final_pred_err_m": [0.0078949]}  # fmt: skip
    pd.DataFrame(columns).to_csv(tmp_path / "summary.csv", index=False)
    shown = Path("out") / "metrics.csv"
    assert final_message(tmp_path, shown) == (
        "after 40 observations: orientation 1.23°, location 4.56 mm, prediction 7.89 mm "
        "(summary: out/summary.csv; learned robot: out/model.yaml; plot: bodyschema-plot out/metrics.csv)")
    # a recorded data set has no true chain: only the prediction error is shown
    pd.DataFrame({**columns, "final_orient_err_deg": [None], "final_loc_err_m": [None]}).to_csv(
        tmp_path / "summary.csv", index=False)
    assert final_message(tmp_path, shown).startswith("after 40 observations: prediction 7.89 mm (summary:")
    # ... and beside the mean the median held-out error, which the data's glitches do not pull
    pd.DataFrame({"step": [0, 40], "pred_median_m": [0.05, 0.0012345]}).to_csv(tmp_path / "metrics.csv", index=False)
    assert final_message(tmp_path, shown).startswith(
        "after 40 observations: prediction 7.89 mm, median 1.23 mm (summary:")
    (tmp_path / "metrics.csv").unlink()
    # pixels and a head camera: the last metrics row's reprojection and camera-frame errors too
    pd.DataFrame({"step": [0, 40], "pred_err_px": [80.0, 0.4567], "pred_err_cam_m": [0.05, 0.000491]}).to_csv(
        tmp_path / "metrics.csv", index=False)
    assert final_message(tmp_path, shown).startswith(
        "after 40 observations: prediction 7.89 mm, reprojection 0.46 px, in the head camera 0.49 mm (summary:")


@pytest.mark.parametrize("override, message", [
    ("camera.direction=[0,0,0]", "camera.direction has zero length"),
    ("camera.half_angle_deg=180", r"camera.half_angle_deg must be in \(0, 180\), got 180.0"),
    ("camera.near_m=2.5", "camera needs 0 <= near_m < far_m, got near 2.5, far 2.0"),
])  # fmt: skip
def test_a_bad_camera_cone_is_a_config_error_naming_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        RunConfig.from_dictconfig(_compose("camera=baltazar_head", override))


@pytest.mark.parametrize("mode", ["exact", "uniform"])
def test_the_marker_orientations_initial_error_is_the_configured_turn(mode):
    """sensor=pose: the learner starts from the true marker orientation turned by a rotation vector whose
    components are exactly ±sd (init.mode=exact: a turn of √3 sd) or uniform in ±√3 sd (uniform)."""
    import math

    from bodyschema.body import kinematics
    from bodyschema.runner import RunStreams, build_world

    angles = []
    for seed in range(40 if mode == "uniform" else 5):
        cfg = RunConfig.from_dictconfig(_compose("sensor=pose", "robot=baltazar4", f"init.mode={mode}",
                                                 "init.orientation_sd_deg=4", f"seed={seed}"))  # fmt: skip
        world, learner = build_world(cfg, cfg.noise.model(), RunStreams.from_seed(seed))
        turn = kinematics.matrix_to_rotvec(kinematics.rotvec_to_matrix(learner.chain.marker_rotation)
                                           @ kinematics.rotvec_to_matrix(world.robot.chain.marker_rotation).T)  # fmt: skip
        angles.append(np.degrees(np.abs(turn)))
    angles = np.array(angles)
    if mode == "exact":
        np.testing.assert_allclose(angles, 4.0, rtol=1e-9)
    else:
        assert angles.max() <= 4.0 * math.sqrt(3) + 1e-9 and angles.max() > 0.9 * 4.0 * math.sqrt(3)
        assert np.mean(angles**2) == pytest.approx(16.0, rel=0.25)  # variance sd² per component


@pytest.mark.parametrize("group, option", [(g, o) for g, o in OPTIONS if g in ("init", "noise")])
def test_every_key_of_the_group_can_be_set_on_any_of_its_options(group, option):
    """`init.orientation_sd_deg=4` must work with init=sim as with init=nominal: each option's YAML holds
    every field of the group's typed config (an absent key is a Hydra struct error, not a default)."""
    import dataclasses

    from bodyschema.config import InitConfig, NoiseConfig

    schema = {"init": InitConfig, "noise": NoiseConfig}[group]
    for field in dataclasses.fields(schema):
        value = 0.5 if field.name in ("axis_sd", "point_sd_m", "orientation_sd_deg", "state_noise_var",
                                      "measurement_var_m2", "sensor_var_m2") else None  # fmt: skip
        if value is None:
            continue
        cfg = RunConfig.from_dictconfig(_compose(f"{group}={option}", f"{group}.{field.name}={value}"))
        assert getattr(getattr(cfg, group), field.name) == value, field.name


def test_an_estimated_noise_in_simulation_needs_the_simulated_sensors_variance():
    """noise.measurement_var_m2=auto starts from the simulated sensor's variance: without
    noise.sensor_var_m2 a simulated run is refused by name; with it, it starts."""
    from bodyschema.assembly import fresh_state

    cfg = RunConfig.from_dictconfig(_compose("noise.measurement_var_m2=auto", "estimator=robust"))
    with pytest.raises(ConfigError, match=r"^noise\.measurement_var_m2=auto in simulation needs noise\.sensor_var_m2"):
        fresh_state(cfg, cfg.noise.model())
    cfg = RunConfig.from_dictconfig(_compose("noise.measurement_var_m2=auto", "noise.sensor_var_m2=1e-4",
                                             "estimator=robust"))  # fmt: skip
    assert fresh_state(cfg, cfg.noise.model()).estimator.n_learned == 0
