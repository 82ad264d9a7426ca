"""Recorded data sets: joint angles and measured marker positions, one row per measurement.

Format: CSV with a header; joint columns ``q1 … qn`` (radians, in chain order) or named
after the robot's joints, and the sensor's columns (docs/sensors.md): ``x, y, z`` (metres,
measurement frame) for points, ``u, v`` or ``u1, v1, u2, v2`` (pixels) for cameras, ``x, y, z, qw,
qx, qy, qz`` for poses; other columns are ignored. Every cell is checked: a missing column, a joint
count that does not match the prior robot, a non-numeric or non-finite value, units clearly off
(|q| > 4π rad, |x|,|y|,|z| > 100 m, |u|,|v| > 10⁵ px) or a quaternion that is not of unit length
raise a ``ValueError`` naming the file, the line and the column — or, with ``skip_bad_rows``, drop
those rows with a warning that says how many.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bodyschema.observations import NoiseModel
from bodyschema.results import check_output_file
from bodyschema.robots import Robot
from bodyschema.sensors import POINT, QUATERNION_TOLERANCE, Sensor

if TYPE_CHECKING:
    pass

__all__ = ["Dataset", "read_dataset", "write_dataset", "MAX_ABS_ANGLE_RAD", "MAX_ABS_POSITION_M"]

MAX_ABS_ANGLE_RAD = 4 * math.pi
MAX_ABS_POSITION_M = 100.0
MAX_ABS_PIXEL = 1e5


#: world.units: the unit of a recorded data set's position columns, and its factor to metres
UNITS = {"m": 1.0, "mm": 1e-3}


def _column_rule(column: str, units: str = "m") -> tuple[float, str]:
    """(largest |value|, what the unit is) of a measurement column (``MARKER.COLUMN`` too)."""
    column = column.rsplit(".", 1)[-1]
    if column.startswith(("u", "v")):
        return MAX_ABS_PIXEL, "px (|u|,|v| must be <= 1e5)"
    if column.startswith("q"):
        return 1.0 + QUATERNION_TOLERANCE, "(a unit quaternion's components are within ±1)"
    if units == "mm":
        return MAX_ABS_POSITION_M, "mm (|x|,|y|,|z| must be <= 100 m)"
    return MAX_ABS_POSITION_M, "m (|x|,|y|,|z| must be <= 100 m; did you mean millimetres? set world.units=mm)"


@dataclass(frozen=True, eq=False)
class Dataset:
    """Recorded measurements: ``theta`` (m, n) radians, ``y`` (m, d) the sensor's measurements (metres for
    points), and their file lines."""

    theta: np.ndarray
    y: np.ndarray
    lines: np.ndarray
    source: str

    def __len__(self) -> int:
        return self.theta.shape[0]

    def split(self, test_fraction: float, rng: np.random.Generator) -> tuple[Dataset, Dataset]:
        """(training rows, held-out rows), a random split drawn from ``rng``."""
        if not 0.0 < test_fraction < 1.0:
            raise ValueError(f"world.test_fraction must be in (0, 1), got {test_fraction}")
        order = rng.permutation(len(self))
        n_test = max(1, int(round(test_fraction * len(self))))
        if n_test >= len(self):
            raise ValueError(f"{self.source}: {len(self)} rows leave none for training at test_fraction {test_fraction}")
        test, train = np.sort(order[:n_test]), np.sort(order[n_test:])
        return self._subset(train), self._subset(test)

    def _subset(self, rows: np.ndarray) -> Dataset:
        return Dataset(self.theta[rows], self.y[rows], self.lines[rows], self.source)


def _joint_columns(columns: list[str]) -> list[str]:
    joints = sorted((c for c in columns if c.startswith("q") and c[1:].isdigit()), key=lambda c: int(c[1:]))
    return joints


def _check_field_counts(path: Path, n_fields: int) -> None:
    """A row with more or fewer fields than the header is an error naming its line (pandas would shift
    a longer first row into an index, or pad a shorter one)."""
    import csv

    with open(path, newline="") as handle:
        for line, fields in enumerate(csv.reader(handle), start=1):
            if line > 1 and fields and len(fields) != n_fields:
                raise ValueError(f"{path}: line {line} has {len(fields)} fields, the header has {n_fields}")


def read_dataset(path: str | Path, n_joints: int, skip_bad_rows: bool = False,
                 joint_names: list[str] | tuple[str, ...] | None = None, sensor: Sensor = POINT,
                 units: str = "m", named: bool = False) -> Dataset:  # fmt: skip
    """Read and validate a recorded data set for a robot of ``n_joints`` joints measured by ``sensor``.

    The joint columns are ``q1 … qn`` or, if those are absent, the robot's ``joint_names``
    (in any column order; the chain order is the names' order); ``named`` (a tree) requires the names.
    ``units`` (``m`` or ``mm``) is the unit of the sensor's position columns; they are returned in metres.
    With several markers (columns ``MARKER.COLUMN``) a marker whose cells are all empty is not seen in
    that row (NaN); a row that sees no marker is dropped with a warning.
    """
    import pandas as pd  # here, not at import: 0.6 s of every command's start

    if units not in UNITS:
        raise ValueError(f"world.units must be one of {', '.join(UNITS)}, got {units!r}")
    measured = list(sensor.columns)
    path = Path(path)
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such data file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read data file ({exc})") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ValueError(f"{path}: not a CSV table ({str(exc).strip().splitlines()[0]})") from None
    columns = [str(c).strip() for c in table.columns]
    table.columns = columns
    _check_field_counts(path, len(columns))
    for column in measured:
        if column not in columns:
            raise ValueError(f"{path}: missing column '{column}' (header: {', '.join(columns)})")
    joints = _joint_columns(columns)
    expected = [f"q{i}" for i in range(1, n_joints + 1)]
    names = list(joint_names or [])
    if named:
        _check_joint_names(path, columns, names)
        expected = names
    elif joints != expected and not joints and names and all(n in columns for n in names):
        expected = names  # the user's own joint names instead of q1 … qn
    elif joints != expected:
        found = ", ".join(joints) or "none"
        named = f" or the joint names {', '.join(names)}" if names else ""
        raise ValueError(f"{path}: joint columns {found} do not match the prior robot's {n_joints} joints "
                         f"(expected q1 … q{n_joints}{named})")  # fmt: skip
    if table.empty:
        raise ValueError(f"{path}: no data rows")
    values = {}
    bad = np.zeros(len(table), dtype=bool)
    first_problem = None
    several = sensor.n_markers > 1  # then a marker's empty cells say it was not seen
    empty = {}
    for column in expected + measured:
        cells = table[column].str.strip()
        numbers = pd.to_numeric(cells, errors="coerce").to_numpy(dtype=float)
        if column in sensor.position_columns:
            numbers = numbers * UNITS[units]
        is_joint = column not in measured
        limit, unit = (MAX_ABS_ANGLE_RAD, "rad (|q| must be <= 4π)") if is_joint else _column_rule(column, units)
        empty[column] = (cells == "").to_numpy() if several and not is_joint else np.zeros(len(table), bool)
        problem = (~np.isfinite(numbers) & ~empty[column]) | (np.abs(numbers) > limit)
        if problem.any() and first_problem is None:
            row = int(np.flatnonzero(problem)[0])
            raw = table[column].iloc[row]
            reason = "is not a finite number" if not np.isfinite(numbers[row]) else f"is out of range in {unit}"
            first_problem = f"{path}: line {row + 2}, column '{column}': value {raw!r} {reason}"
        bad |= problem
        values[column] = numbers
    if several:
        bad, first_problem = _check_marker_cells(path, sensor, empty, bad, first_problem)
    quaternions = [measured[i : i + 4] for i, c in enumerate(measured) if c.rsplit(".", 1)[-1] == "qw"]
    for quaternion in quaternions:  # each pose's quaternion must be of unit length
        norm = np.linalg.norm(np.column_stack([values[c] for c in quaternion]), axis=1)
        problem = np.isfinite(norm) & (np.abs(norm - 1.0) > QUATERNION_TOLERANCE) & ~bad
        if problem.any() and first_problem is None:
            row = int(np.flatnonzero(problem)[0])
            named = ", ".join(f"'{c}'" for c in quaternion)
            first_problem = (f"{path}: line {row + 2}, columns {named}: the quaternion has norm "
                             f"{norm[row]:.6g}, not 1 (within {QUATERNION_TOLERANCE:g}); write it as w, x, y, z")  # fmt: skip
        bad |= problem
    if bad.any():
        if not skip_bad_rows:
            more = f" ({int(bad.sum())} bad rows in all; world.skip_bad_rows=true skips them)" if bad.sum() > 1 else ""
            raise ValueError(first_problem + more)
        print(f"warning: {path}: skipped {int(bad.sum())} of {len(table)} rows with bad values "
              f"(first: {first_problem.split(': ', 1)[1]})", file=sys.stderr)  # fmt: skip
        if bad.all():
            raise ValueError(f"{path}: every row has a bad value")
    keep = ~bad
    if several:  # a row that sees no marker teaches nothing
        blind = keep & np.all(np.column_stack([empty[c] for c in measured]), axis=1)
        if blind.all() or blind[keep].all():
            raise ValueError(f"{path}: no row sees any marker (every marker column is empty)")
        if blind.any():
            print(f"warning: {path}: dropped {int(blind.sum())} of {len(table)} rows that see no marker "
                  f"(first: line {int(np.flatnonzero(blind)[0]) + 2})", file=sys.stderr)  # fmt: skip
        keep &= ~blind
    theta = np.column_stack([values[c] for c in expected])[keep]
    y = sensor.parse(np.column_stack([values[c] for c in measured])[keep])
    return Dataset(theta, y, np.flatnonzero(keep) + 2, str(path))


def _check_joint_names(path: Path, columns: list[str], names: list[str]) -> None:
    """Every joint of a tree has its named column; a missing one names the closest header column."""
    import difflib

    missing = [n for n in names if n not in columns]
    if not missing:
        return
    close = difflib.get_close_matches(missing[0], [c for c in columns if c not in names], n=1, cutoff=0.6)
    hint = (f"; line 1, column {columns.index(close[0]) + 1} is '{close[0]}', which is not a joint of the robot"
            if close else "")  # fmt: skip
    raise ValueError(f"{path}: no column for joint '{missing[0]}' ({len(missing)} of the robot's {len(names)} joints "
                     f"missing; a tree's data set names every joint){hint}")  # fmt: skip


def _check_marker_cells(path: Path, sensor: Sensor, empty: dict, bad: np.ndarray, first_problem: str | None):
    """A marker is seen (every cell a number) or not (every cell empty), never half: (bad rows, first problem)."""
    width = len(sensor.marker_columns)
    measured = list(sensor.columns)
    for k, marker in enumerate(sensor.markers):
        block = np.column_stack([empty[c] for c in measured[k * width : (k + 1) * width]])
        half = block.any(axis=1) & ~block.all(axis=1)
        if half.any() and first_problem is None:
            row = int(np.flatnonzero(half)[0])
            column = measured[k * width + int(np.flatnonzero(block[row])[0])]
            first_problem = (f"{path}: line {row + 2}, column '{column}': empty while marker '{marker}' has other "
                             "values in that row (a marker not seen leaves every one of its cells empty)")  # fmt: skip
        bad = bad | half
    return bad, first_problem


def write_dataset(path: str | Path, robot: Robot, noise: NoiseModel, n_rows: int, rng: np.random.Generator,
                  named: bool | None = None) -> Dataset:  # fmt: skip
    """Simulate ``n_rows`` measurements of ``robot`` by its sensor (uniform in its box, seen by its camera
    and sensor) with the sensor noise (``noise`` for points) and write them in the recorded format.

    A ``robot`` that bends (its model carries a compliance, docs/compliance.md) is measured where it
    sags, while the file records the commanded angles — as a real arm whose encoders sit on the motor
    side. ``named``: joint columns by name (a tree's format; default: when ``robot`` is a tree), else
    ``q1 … qn`` (a chain's, also for a chain made to bend)."""
    sigma = math.sqrt(noise.simulated_var_m2)
    import pandas as pd

    named = robot.is_tree if named is None else named
    thetas, ys = [], []
    while sum(len(t) for t in thetas) < n_rows:
        theta = robot.sample(rng, n_rows)
        if robot.sensor.name == "point" and not robot.is_tree:
            y_true = robot.chain.forward(theta)
            seen = np.ones(n_rows, bool) if robot.camera is None else robot.camera.visible(y_true)
            thetas.append(theta[seen])
            ys.append(y_true[seen] + sigma * rng.standard_normal((int(seen.sum()), 3)))
            continue
        measured = [robot.sensor.simulate(robot.chain, t, rng, noise) for t in theta]
        if robot.is_tree:  # a marker the cameras cannot see is left empty
            shown = robot.sees_markers(robot.chain, theta)
            measured = [None if y is None else robot.sensor.hide_unseen(y, k) for y, k in zip(measured, shown)]
        seen = np.array([y is not None for y in measured]) & robot.sees(robot.chain, theta)
        thetas.append(theta[seen])
        ys.append(np.array([y for y, ok in zip(measured, seen) if ok]).reshape(-1, robot.sensor.dim))
    theta, y = np.vstack(thetas)[:n_rows], np.vstack(ys)[:n_rows]
    names = list(robot.joint_names) if named else [f"q{i + 1}" for i in range(robot.n_joints)]
    table = pd.DataFrame(theta, columns=names)  # a tree's data set names every joint
    table[list(robot.sensor.columns)] = robot.sensor.to_columns(y) if len(y) else np.zeros((0, len(robot.sensor.columns)))
    table.to_csv(path, index=False, float_format="%.17g")
    return Dataset(theta, y, np.arange(n_rows) + 2, str(path))


def main(argv: list[str] | None = None) -> None:
    """``bodyschema-dataset``: write a simulated data set (and the truth and a perturbed prior) to try the tool."""
    import argparse

    from bodyschema import robots, urdf

    parser = argparse.ArgumentParser(prog="bodyschema-dataset", description=main.__doc__.split(":", 1)[1].strip())
    parser.add_argument("--robot", default="baltazar",
                        help=f"a built-in robot ({', '.join(sorted(robots.BUILTIN))}), a YAML robot file or a URDF")
    parser.add_argument("--base-link", help="URDF only: the link the chain starts at (the measurement frame)")
    parser.add_argument("--tip-link", help="URDF only: the link that carries the marker")
    parser.add_argument("--marker", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"),
                        help="URDF only: the marker in the tip link's frame, metres")  # fmt: skip
    parser.add_argument("--rows", type=int, default=500)
    parser.add_argument("--sensor-var-m2", type=float, default=1e-4,
                        help="the point sensor's noise variance per coordinate (m²)")
    parser.add_argument("--sensor", default="point",
                        help="what is recorded: a sensor preset (point, pixel, stereo, baltazar_stereo, pose; "
                             "conf/sensor/), with its noise and camera pose")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="the data CSV to write")
    parser.add_argument("--build-error-deg", type=float, default=0.0,
                        help="simulate a real arm that differs from --robot: axes tilted by up to this angle")
    parser.add_argument("--build-error-m", type=float, default=0.0,
                        help="... and axis points and marker off by up to this length (metres)")
    parser.add_argument("--compliance-deg", type=float, default=0.0,
                        help="the robot bends (docs/compliance.md): each loaded joint sags by up to this angle "
                             "at its largest gravity torque (unit masses at the joint centres and markers)")
    parser.add_argument("--gravity-deflection-deg", type=float, default=None,
                        help="the same as --compliance-deg (its earlier name)")
    parser.add_argument("--compliance-spread", type=float, default=0.0,
                        help="each joint's peak sag drawn in [1 - s, 1 + s] x --compliance-deg (seeded)")
    parser.add_argument("--lateral-deg", type=float, default=0.0,
                        help="... and turns by up to this about each of its two lateral axes")
    parser.add_argument("--tilt-deg", type=float, nargs=2, default=(0.0, 0.0), metavar=("ALPHA", "BETA"),
                        help="the measurement frame is not level: gravity turned about x, then y (degrees)")
    parser.add_argument("--truth-out", type=Path, help="also write the true robot (YAML)")
    parser.add_argument("--prior-out", type=Path, help="also write a perturbed prior robot (YAML)")
    parser.add_argument("--prior-angle-deg", type=float, default=5.0)
    parser.add_argument("--prior-length-m", type=float, default=0.02)
    args = parser.parse_args(argv)
    try:
        for option, path in (("--out", args.out), ("--truth-out", args.truth_out), ("--prior-out", args.prior_out)):
            if path is not None:
                check_output_file(path, option)
                path.parent.mkdir(parents=True, exist_ok=True)
        robot = urdf.load_any(args.robot, args.base_link, args.tip_link, args.marker)
        if args.rows < 1:
            raise ValueError(f"--rows must be >= 1, got {args.rows}")
        if args.build_error_deg < 0 or args.build_error_m < 0:
            raise ValueError("--build-error-deg and --build-error-m must be >= 0")
        rng = np.random.default_rng(args.seed)
        perturb = robots.perturb_body if robot.is_tree else robots.perturb
        if args.build_error_deg or args.build_error_m:  # the arm as built, not as drawn
            built = perturb(robot.chain, rng, math.radians(args.build_error_deg), args.build_error_m)
            robot = robot.with_chain(built)
        from bodyschema.config import CameraSensorConfig, ConfigError, WorldComplianceConfig, load_sensor_preset

        sag = args.compliance_deg if args.gravity_deflection_deg is None else args.gravity_deflection_deg
        bend = WorldComplianceConfig(sag, args.lateral_deg, args.compliance_spread, list(args.tilt_deg))
        try:
            bend.check()
        except ConfigError as exc:  # name the command line's options, not the run config's keys
            raise ValueError(str(exc).replace("world.compliance.joint_deg", "--compliance-deg")
                             .replace("world.compliance.lateral_deg", "--lateral-deg")
                             .replace("world.compliance.spread", "--compliance-spread")
                             .replace("world.compliance.tilt_deg", "--tilt-deg")) from None  # fmt: skip
        named, rigid = robot.is_tree, robot
        robot = bend.apply(robot, args.seed)

        sensor_cfg = load_sensor_preset(args.sensor)
        if isinstance(sensor_cfg, CameraSensorConfig) and sensor_cfg.triangulate:
            raise ValueError(f"--sensor {args.sensor}: a data set records the pixels; triangulate when learning "
                             "(sensor.triangulate=true)")  # fmt: skip
        measured = sensor_cfg.place(robot)
        measured = measured.with_sensor(sensor_cfg.build(measured.chain, measured))
        write_dataset(args.out, measured, NoiseModel(args.sensor_var_m2), args.rows, rng, named)
        if args.truth_out:
            robots.to_yaml(robot, args.truth_out)  # a bending truth with its compliance section
        if args.prior_out:  # what a user has: the rigid drawing, a little off
            prior = perturb(rigid.chain, rng, math.radians(args.prior_angle_deg), args.prior_length_m)
            robots.to_yaml(rigid.with_chain(prior), args.prior_out)
    except ValueError as exc:
        print(f"bodyschema-dataset: error: {exc}", file=sys.stderr)
        sys.exit(2)
    for path in (args.out, args.truth_out, args.prior_out):
        if path:
            print(path)
