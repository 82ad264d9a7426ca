"""Identifiability diagnostics (bodyschema/diagnostics.py) against a second computation: the Jacobian by
central differences of the forward kinematics, reduced with a different orthonormal basis of each
axis's normal plane (scipy's null space). Singular values, the observability indices O1–O4, the
condition number and the posterior deviations do not depend on that choice of basis."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import block_diag, null_space

from bodyschema import robots
from bodyschema.diagnostics import POINT_SD_WARN_M, diagnose


def _reduced_fd_jacobian(chain, thetas):
    """(3 m, 4 n + 3) Jacobian of the marker positions by central differences, in a basis of our own."""
    x = chain.params()
    columns = []
    for j in range(x.size):
        step = np.zeros(x.size)
        step[j] = 1e-6
        columns.append(((chain.with_params(x + step).forward(thetas) - chain.with_params(x - step).forward(thetas))
                        / 2e-6).ravel())  # fmt: skip
    J = np.column_stack(columns)
    planes = [null_space(axis[None, :] / np.linalg.norm(axis)) for axis in chain.axes]  # (3, 2) each
    U = block_diag(*[b for plane in planes for b in (plane, plane)], np.eye(3))
    return J @ U, U


@pytest.mark.parametrize("robot_name, m", [("baltazar4", 40), ("baltazar", 25)])
def test_observability_indices_and_deviations_match_a_second_computation(robot_name, m):
    robot = robots.load(robot_name)
    thetas = robot.sample(np.random.default_rng(3), m)
    var_m2 = 1e-6
    report = diagnose(robot.chain, robot.joint_names, thetas, None, var_m2)
    J, U = _reduced_fd_jacobian(robot.chain, thetas)
    sv = np.linalg.svd(J, compute_uv=False)
    r = U.shape[1]
    assert report["rank"] == r == 4 * robot.n_joints + 3 and report["n_measurements"] == m
    expected = {"O1": math.exp(np.mean(np.log(sv))) / math.sqrt(m), "O2": sv[-1] / sv[0], "O3": sv[-1],
                "O4": sv[-1] ** 2 / sv[0]}  # fmt: skip
    assert report["observability"] == pytest.approx(expected, rel=1e-6)
    assert report["condition_number"] == pytest.approx(sv[0] / sv[-1], rel=1e-6)
    # without an estimator's covariance: the Fisher information's inverse, largest deviation per block
    P = U @ np.linalg.inv(J.T @ J / var_m2) @ U.T
    for i, joint in enumerate(report["joints"]):
        axis_sd = math.degrees(math.sqrt(np.linalg.eigvalsh(P[6 * i : 6 * i + 3, 6 * i : 6 * i + 3]).max()))
        point_sd = math.sqrt(np.linalg.eigvalsh(P[6 * i + 3 : 6 * i + 6, 6 * i + 3 : 6 * i + 6]).max())
        assert joint["axis_sd_deg"] == pytest.approx(axis_sd, rel=1e-5)
        assert joint["location_sd_m"] == pytest.approx(point_sd, rel=1e-5)
    assert report["warnings"] == []  # 1 mm noise, full rank: everything identified


def test_deviations_above_the_bounds_are_warned_joint_by_joint():
    robot = robots.load("baltazar4")
    thetas = robot.sample(np.random.default_rng(3), 40)
    quiet = diagnose(robot.chain, robot.joint_names, thetas, None, 1e-6)
    # the deviations scale with σ: every location sd just above 50 mm, then every one just below
    sds = [j["location_sd_m"] for j in quiet["joints"]]
    noisy = diagnose(robot.chain, robot.joint_names, thetas, None, 1e-6 * (1.01 * POINT_SD_WARN_M / min(sds)) ** 2)
    located = [w for w in noisy["warnings"] if "axis location poorly identified" in w]
    assert len(located) == robot.n_joints and all(f"'{name}'" in w for name, w in zip(robot.joint_names, located))
    sd = noisy["joints"][0]["location_sd_m"]
    assert located[0] == (f"joint '{robot.joint_names[0]}': axis location poorly identified (posterior sd "
                          f"{sd * 1e3:.0f} mm > 50 mm); collect configurations that turn this joint through a "
                          "wider range")  # fmt: skip
    calm = diagnose(robot.chain, robot.joint_names, thetas, None, 1e-6 * (0.99 * POINT_SD_WARN_M / max(sds)) ** 2)
    assert not any("axis location" in w for w in calm["warnings"])


def test_too_few_measurements_are_rank_deficient_with_zero_indices():
    robot = robots.load("baltazar")
    thetas = robot.sample(np.random.default_rng(0), 3)  # 9 rows for 27 observable parameters
    report = diagnose(robot.chain, robot.joint_names, thetas, None, 1e-6)
    assert report["rank"] == 9 and report["condition_number"] is None
    assert report["observability"] == {"O1": 0.0, "O2": 0.0, "O3": 0.0, "O4": 0.0}
    assert ("the data determine 9 of 27 parameters (rank-deficient Jacobian): collect more, and more varied, "
            "configurations") in report["warnings"]
    assert all(j["axis_sd_deg"] is None for j in report["joints"])  # no covariance from a singular information


def test_no_measurements_identify_nothing_and_the_prior_covariance_still_gives_deviations():
    robot = robots.load("baltazar4")
    report = diagnose(robot.chain, robot.joint_names, np.zeros((0, 4)), None, 1e-6)
    assert report["rank"] == 0 and report["condition_number"] is None and report["n_measurements"] == 0
    assert report["observability"] == {"O1": 0.0, "O2": 0.0, "O3": 0.0, "O4": 0.0}
    assert "no measurements: nothing is identified beyond the prior" in report["warnings"]
    assert all(j["axis_sd_deg"] is None and j["location_sd_m"] is None for j in report["joints"])
    # with the learner's (here the prior's) covariance: its deviations, 0.01 rad → 0.573° per axis
    P = np.diag(np.full(robot.chain.n_params, 0.01**2))
    P[:3, :3] = -1e-30 * np.eye(3)  # round-off below zero in one block: a deviation of 0, not an error
    joints = diagnose(robot.chain, robot.joint_names, np.zeros((0, 4)), P, 1e-6)["joints"]
    assert joints[0]["axis_sd_deg"] == 0.0
    assert [j["axis_sd_deg"] for j in joints[1:]] == pytest.approx([math.degrees(0.01)] * 3)
    assert [j["location_sd_m"] for j in joints] == pytest.approx([0.01] * 4)
