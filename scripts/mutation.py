"""``make mutation``: which plausible bugs does the test suite let through? (cosmic-ray)

For each module that decides the numbers, cosmic-ray puts one small bug at a time into a copy of
the tree (a flipped sign or operator, a changed number or comparison, a negated condition, a
dropped ``-``) and runs that module's tests; a mutant the tests pass *survives*. To fit a 2-core
machine, the operators are the plausible-bug ones (no bitwise or exotic arithmetic replacements),
and each module is sampled to ``--per-module`` mutants with a fixed seed, so a run is reproducible
and its score an unbiased estimate of the module's full score. Two modules run at a time.

    python scripts/mutation.py [--per-module 40] [--modules metrics kinematics ...] [--out outputs/mutation]

Writes ``OUT/summary.csv`` (per module: mutants, killed, survived, equivalent, timeouts, incompetent,
score = killed / (killed + survived), the accepted equivalents left out) and ``OUT/survivors.txt``
(every surviving mutant's diff, to read and decide: a missing test, or an equivalent mutant that no
test can catch, which then goes into ``EQUIVALENT`` with its reason). Not part of CI.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import sqlite3
import subprocess
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable

#: module -> the tests that hold it (run with -x: the first failure kills the mutant)
MODULES = {
    "kinematics": ("bodyschema/body/kinematics.py", ["test_kinematics", "test_sensors"]),
    "sensors": ("bodyschema/sensors/base.py", ["test_sensors", "test_datasets", "test_body"]),
    "camera_sensor": ("bodyschema/sensors/camera.py", ["test_sensors", "test_datasets", "test_body"]),
    "pose_sensor": ("bodyschema/sensors/pose.py", ["test_sensors", "test_datasets"]),
    "layout": ("bodyschema/body/layout.py", ["test_body", "test_sensors", "test_kinematics", "test_criteria",
                                         "test_compliance"]),
    "tree": ("bodyschema/body/tree.py", ["test_body"]),
    "metrics": ("bodyschema/metrics.py", ["test_metrics", "test_sensors"]),
    "estimators": ("bodyschema/estimators/__init__.py", ["test_estimators", "test_rls", "test_sensors", "test_runner"]),
    "rls": ("bodyschema/estimators/rls.py", ["test_components", "test_rls", "test_estimators"]),
    "robust": ("bodyschema/estimators/robust.py", ["test_components", "test_robust", "test_sensors", "test_trust",
                                                "test_compliance"]),
    "ukf": ("bodyschema/estimators/ukf.py", ["test_components", "test_estimators", "test_sensors"]),
    "batch": ("bodyschema/estimators/batch.py", ["test_components", "test_estimators", "test_sensors", "test_robust",
                                              "test_compliance"]),
    "hersch": ("bodyschema/estimators/hersch.py", ["test_components", "test_estimators"]),
    "sgd": ("bodyschema/estimators/sgd.py", ["test_components", "test_estimators", "test_runner"]),
    "criteria": ("bodyschema/criteria/__init__.py", ["test_criteria", "test_sensors"]),
    "selectors": ("bodyschema/selectors/__init__.py", ["test_selectors", "test_sensors", "test_batches",
                                                       "test_expected_criterion"]),
    "direct": ("bodyschema/selectors/direct.py", ["test_components", "test_selectors", "test_motion"]),
    "bayesopt": ("bodyschema/selectors/bayesopt.py", ["test_components", "test_selectors", "test_surrogate"]),
    "pool": ("bodyschema/selectors/pool.py", ["test_components", "test_selectors", "test_real_robots"]),
    "runner": ("bodyschema/runner.py", ["test_runner", "test_estimators", "test_usability", "test_reliability",
                                        "test_trust"]),
    "assembly": ("bodyschema/assembly.py", ["test_runner", "test_tree_data", "test_reliability", "test_trust"]),
    "recorder": ("bodyschema/recorder.py", ["test_runner", "test_reliability", "test_tree_data", "test_trust",
                                            "test_estimators"]),
    "learner": ("bodyschema/learner.py", ["test_usability", "test_tree_data", "test_trust", "test_real_robots"]),
    "observations": ("bodyschema/observations.py", ["test_tree_data", "test_sensors", "test_body", "test_runner"]),
    "urdf": ("bodyschema/urdf.py", ["test_real_robots", "test_robots", "test_trust"]),
    "datasets": ("bodyschema/datasets.py", ["test_datasets", "test_tree_data", "test_real_robots", "test_sensors", "test_trust"]),
    "diagnostics": ("bodyschema/diagnostics.py", ["test_diagnostics", "test_sensors", "test_real_robots", "test_trust"]),
    "alignment": ("bodyschema/alignment.py", ["test_alignment", "test_trust"]),
    "results": ("bodyschema/results.py", ["test_trust", "test_runner", "test_reliability"]),
    "config": ("bodyschema/config.py", ["test_sensors", "test_runner", "test_body"]),
    "kernel": ("bodyschema/criteria/kernel.py", ["test_criteria", "test_body", "test_sensors", "test_compliance"]),
    "compliance": ("bodyschema/body/compliance.py", ["test_compliance"]),
    "sensor_tree": ("bodyschema/sensors/tree.py", ["test_compliance", "test_body", "test_criteria"]),
    "robots": ("bodyschema/robots.py", ["test_compliance", "test_robots", "test_body"]),
    "motion": ("bodyschema/motion.py", ["test_motion"]),
    "resume": ("bodyschema/resume.py", ["test_resume"]),
    "markers": ("bodyschema/vision/markers.py", ["test_vision"]),
    "camera_files": ("bodyschema/vision/camera_files.py", ["test_vision"]),
    "bags": ("bodyschema/bags.py", ["test_bags"]),
    "rendered": ("bodyschema/rendered.py", ["test_rendered"]),
    "numerics": ("bodyschema/numerics.py", ["test_numerics"]),
    "collect": ("bodyschema/collect.py", ["test_numerics", "test_sweeps", "test_usability", "test_reliability"]),
}

#: surviving mutants accepted as equivalent (no test can tell them from the original), each with its
#: reason: (module, a regular expression the mutated line matches, why). They are reported apart and
#: left out of the score.
EQUIVALENT = [
    ("bodyschema/vision/camera_files.py", r'data\.size // \(rows or [0-9]+\)',
     "every caller passes rows (3 for K, 1 for the distortion): the fallback is never taken"),
    ("bodyschema/vision/camera_files.py", r"if d\.size > 4 and np\.any\(d\[5:\] != 0\)",
     "five coefficients leave d[5:] empty: nothing to refuse"),
    ("bodyschema/rendered.py", r"if len\((images|self\.scene\.cameras)\) <= 1 else", "a scene renders at least one camera"),
    ("bodyschema/rendered.py", r"useFixedBase=False", "the scene never steps the simulation: a free base stays where it is loaded"),
    ("bodyschema/rendered.py", r"computeForwardKinematics=False",
     "resetJointState has just recomputed the link frames that getLinkState returns"),
    ("bodyschema/bags.py", r'if marker_type >= "image":', "a detector built for a bag without images is never used"),
    ("bodyschema/bags.py", r'elif marker_type >= "tf":', "the other marker types (pose, point, image) all sort before 'tf'"),
    ("bodyschema/vision/markers.py", r"corners\[mine\[ ?-1\]\]", "one match is left at that point: its first index is its last"),
    ("bodyschema/vision/camera_files.py", r"abs\(K\[1, 0\]\) >= 1e-9",
     "a lower-left term of exactly 1e-9 px: a calibration file cannot hit the float boundary"),
    ("bodyschema/vision/camera_files.py", r"abs\(K\[0, 1\]\) >= 1e-9",
     "a skew of exactly 1e-9 px: a calibration file cannot hit the float boundary"),
    ("bodyschema/rendered.py", r"\[0\.0, 0\.0, -\(f \+ n\) / \(f - n\), -? ?[0-9.]+ \* f \* n / \(f - n\)\]",
     "OpenGL's depth mapping only orders overlapping surfaces: the rendered scene's one visible body is the plate"),
    ("bodyschema/rendered.py", r"lightAmbientCoeff= ?[0-9.]+, lightDiffuseCoeff= ?[0-9.]+,",
     "with full ambient light more light only brightens: white saturates at 255 and black stays 0"),
    ("bodyschema/bags.py", r'if marker_type >= "tf":',
     "the marker types are pose, point, image and tf: only tf sorts at or after 'tf'"),
    ("bodyschema/rendered.py", r"^NEAR_M, FAR_M = ",
     "near and far enter only the projection's depth row, which orders surfaces and clips: the plate, the one "
     "body seen, is the only surface drawn"),
    ("bodyschema/vision/camera_files.py", r'_ros_matrix\(doc, "distortion_coefficients", path, 0\)',
     "a rows hint of 0 is read as 1 (rows or 1), the distortion's own"),
    ("bodyschema/vision/camera_files.py", r'if file_format >= "ros":',
     "the formats are opencv and ros (checked just above): only ros sorts at or after 'ros'"),
    ("bodyschema/vision/camera_files.py", r"if d\.size > 6 and np\.any",
     "the sizes let through just above are 0, 4, 5, 8, 12 and 14: none is 6"),
    ("bodyschema/vision/markers.py", r"ok = light - dark >= 0\.25 \* np\.ptp\(profile\)",
     "a step exactly a quarter of the profile's range: a float boundary no image hits"),
    ("bodyschema/vision/markers.py", r"np\.linspace\(0\.12, 0\.88, max\(8, int\(length (\+|\*\*) 2\)\)\)",
     "more edge points along each side (one a pixel, or more, against one every two): the same straight-line "
     "fit, denser; it costs time only"),
    ("bodyschema/bags.py", r'if marker_type >= "pose":',
     "the marker types left in that branch are pose, point and image: only pose sorts at or after 'pose'"),
    ("bodyschema/vision/markers.py", r"if mine\.size <= 0:", "an array's size is never negative"),
    ("bodyschema/vision/markers.py", r"0\.5 \* \(fraction\[:, 0\] \+ fraction\[:, - ?2\]\)",
     "the profile reaches past the edge on the light side: its last two samples are both white (the fraction "
     "clipped to 1) unless the edge lies within a sample (0.25 px) of the profile's end"),
    ("bodyschema/vision/camera_files.py", r"np\.concatenate\(\[d, np\.zeros\( ?([6-9]|[1-9][0-9]+)\)\]\)\[:5\]",
     "padding with more zeros than five before taking the first five is the same"),
    ("bodyschema/rendered.py", r"\(cells \+ 2 (/|\*\*) BORDER_CELLS\)",
     "the texture's white border is one cell (BORDER_CELLS = 1): 2 / 1 and 2 ** 1 are 2 * 1"),
    ("bodyschema/bags.py", r'if which >= "header" and',
     "BagTopics accepts only 'header' or 'bag' for the stamp, and 'bag' sorts before 'header'"),
    ("bodyschema/vision/markers.py", r"np\.abs\(corners - quad\)\.max\(\) <= max\(1\.5, 0\.5 \* cell\)",
     "a corner moved by exactly the bound: a sub-pixel fit cannot hit the float boundary"),
    ("bodyschema/vision/markers.py", r"params\.cornerRefinementMaxIterations = (99|101)$",
     "OpenCV's refinement stops when a corner moves under cornerRefinementMinAccuracy (0.01 px) long before the "
     "cap: 99 and 100 give the same corners to the bit on 30 views with subpix, contour and edges (5 differs)"),
    ("bodyschema/bags.py", r"if n != 1 else np\.zeros",
     "read_bag refuses a bag without joint states first: n is never 0, and for n ≥ 1 != 1 and > 1 agree"),
    ("bodyschema/bags.py", r"np\.where\(gap >= 0, gap, np\.inf\)",
     "gap 0 has equal joint states either side: 0/0 is NaN, and NaN > max_velocity is False, as 0/inf = 0 is"),
    ("bodyschema/bags.py", r"np\.where\(gap != 0, gap, np\.inf\)", "the joint states are sorted: a gap is never negative"),
    ("bodyschema/rendered.py", r"^BORDER_CELLS = 0$",
     "the renderer's background is white (255, as the plate's border): without the border the marker still has "
     "its quiet zone"),
    ("bodyschema/rendered.py", r"cell_px = [0-9]+$",
     "the texture's resolution only: 32 or 33 texels a cell map onto the same plate, whose size is "
     "marker_side_m's, and both are finer than the camera's pixels on it"),
    ("bodyschema/rendered.py", r"\[ ?-?[0-9.]+, -?[0-9.]+, -\(f \+ n\) / \(f - n\), -2\.0 \* f \* n / \(f - n\)\]",
     "the depth row only orders surfaces and clips at near/far: the plate, the one body seen, sits far inside both"),
    ("bodyschema/vision/markers.py", r'if spec\.points <= "centre" else',
     "MarkerSpec admits only centre and corners, and 'corners' sorts after 'centre'"),
    ("bodyschema/vision/markers.py", r"and name\[5:\] <= name\[5:\]\.upper\(\)",
     "a name with a lower-case letter sorts after its upper-case form (at that letter): <= keeps the same names as =="),
    ("bodyschema/vision/camera_files.py", r"yaml\.safe_dump\(doc, sort_keys=True",
     "the keys of a camera_info file in another order: every reader (ROS's parsers, this one) looks them up by name"),
    ("bodyschema/datasets.py", r"np\.abs\(norm - 1\.0\) >= QUATERNION_TOLERANCE",
     "a quaternion whose norm is off by exactly the tolerance: a decimal file cannot hit the float boundary"),
    ("bodyschema/body/kinematics.py", r"return y\[ -1\], jac\[0\]|return y\[0\], jac\[ -1\]",
     "a single configuration: y and jac have one row, so index -1 is index 0"),
    ("bodyschema/body/kinematics.py", r"_fk_jac_one\(per_joint\[:, : [24]\], per_joint\[:, 3:\]",
     "a narrower or wider view of the (n, 6) row-major rows: the compiled kernel (no bounds check) reads w[2] "
     "from the same memory"),
    ("bodyschema/sensors/camera.py", r"_project_one\(cams\[k\], points\[i\], z\[i, 2 \* k : [^\]]+\], A\[i, 2 \* k : [^\]]+\]\)",
     "a shorter or longer view starting at the same place: the compiled kernel (no bounds check) writes "
     "both pixels and their Jacobian rows to the same memory"),
    ("bodyschema/sensors/camera.py", r"def look_at\(position_m, target_m, up=",
     "up is a direction: the camera frame uses the normalised cross product (a longer up only makes the "
     "straight-up check stricter)"),
    ("bodyschema/sensors/camera.py", r"^ {20}continue$",
     "Gauss-Newton after convergence: the further steps are below 1e-12 m"),
    ("bodyschema/metrics.py", r"return None if last >= steps\.size - 1",
     "an index is never beyond the last: == and >= agree"),
    ("bodyschema/metrics.py", r"if above\.size <= 0:", "an array's size is never negative: == 0 and <= 0 agree"),
    ("bodyschema/estimators/hersch.py", r"if norm_[la] != 0:", "a norm is never negative: > 0 and != 0 agree"),
    ("bodyschema/diagnostics.py", r"POINT_SD_WARN_M \* (1001\.0|999\.0):\.0f",
     "50 mm written as 50.05 or 49.95 mm: the message rounds it to 50 either way"),
    ("bodyschema/diagnostics.py", r"if s_min != 0 else 0\.0", "a singular value is never negative: > 0 and != 0 agree"),
    ("bodyschema/estimators/robust.py", r"m > max\(self\.checkpoints_, default=0\)",
     "m equal to the last checkpoint is re-solved by the checkpoint branch before this one is reached"),
    ("bodyschema/selectors/direct.py", r"except \(nlopt\.ForcedStop, CosmicRayTestingException\)",
     "nlopt raises RoundoffLimited only when round-off stops DIRECT; no test can provoke it"),
    ("bodyschema/runner.py", r'if str\(HydraConfig\.get\(\)\.mode\) (>|>=) "RunMode\.MULTIRUN":',
     "Hydra's mode is RUN or MULTIRUN, and 'RunMode.RUN' sorts after 'RunMode.MULTIRUN': != and > agree"),
    ("bodyschema/runner.py", r'if __name__ (<=|<) "__main__":',
     "imported, the module's name 'bodyschema.runner' sorts after '__main__'; run, the two are equal"),
    ("bodyschema/estimators/ukf.py", r'if self\.sigma_space >= "observable"',
     "sigma_space is validated to 'full' or 'observable': >= 'observable' holds for 'observable' only"),
    ("bodyschema/estimators/robust.py", r"self\.shape_ = \(sd / sd\[ [12]\]\) \*\* 2",
     "the first three coordinates of every sensor share their noise (x, y, z; u, v, u, v; the pose's position)"),
    ("bodyschema/estimators/robust.py", r"if self\.adapt_noise and d \* m != 2 \* r:",
     "re-solves start at 2 r / d observations (d m >= 2 r): > and != agree there"),
    ("bodyschema/estimators/robust.py", r"runaway_ratio: float = 10\.0, seed: int = (1|-1),",
     "the default seed: the runner and the Learner always pass the run's seed"),
    ("bodyschema/selectors/direct.py", r"seed = int\(rng\.integers\(",
     "the bound of the randomised variants' seed draw: any bound gives a deterministic, stream-dependent seed"),
    ("bodyschema/selectors/bayesopt.py", r"optimise=\(k % self\.refit_every <= 0\)",
     "a remainder by a positive count is never negative: == 0 and <= 0 agree"),
    ("bodyschema/selectors/__init__.py", r"repeat = streak != 0 and",
     "an unseen streak is never negative: > 0 and != 0 agree"),
    ("bodyschema/selectors/direct.py", r'if best\["evals"\] == max_evals:',
     "the count rises by one per call: it reaches max_evals before it could pass it"),
    ("bodyschema/selectors/bayesopt.py", r'self\.ei_max_evals, "GN_DIRECT_L", -?[0-9]+,',
     "GN_DIRECT_L draws no random numbers: the seed is not used"),
    ("bodyschema/criteria/__init__.py", r"sensor\.linear and  chain\.oriented\)",
     "a 3-D point sensor never meets an oriented chain (check_sensor refuses the pair); the numpy path would "
     "give the same gains"),
    ("bodyschema/criteria/__init__.py", r"^ {16}for c in range\( 3\):$",
     "_reduce's third column lands on the next block's first, which the next block (or the marker's) "
     "then overwrites"),
    ("bodyschema/criteria/__init__.py", r"self\._buffers = \(np\.empty\( 4\)",
     "a scratch buffer one larger than needed: only its first 3 entries are used"),
    ("bodyschema/estimators/batch.py", r"% self\.refit_every <= 0:",
     "a remainder by a positive count is never negative: == 0 and <= 0 agree"),
]

#: operators that are not plausible bugs in this code (bitwise and exotic arithmetic, decorators)
EXCLUDED_OPERATORS = re.compile(r"BitAnd|BitOr|BitXor|LShift|RShift|FloorDiv|Mod|Pow|Invert|RemoveDecorator"
                                r"|_Is$|_IsNot$|_Is_|_IsNot_|_In$|_NotIn$")  # fmt: skip


def copy_tree(tree: Path) -> None:
    """The project's tracked files (as they are in the working tree) copied to ``tree``."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    for rel in files.split():
        target = tree / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if (ROOT / rel).is_file():
            shutil.copy2(ROOT / rel, target)


def test_command(tests: list[str]) -> str:
    """pytest on ``tests`` (file stems under tests/), stopping at the first failure."""
    return f"{PYTHON} -m pytest -x -q -p no:cacheprovider {' '.join(f'tests/{t}.py' for t in tests)}"


def run_module(name: str, per_module: int, timeout_s: float, seed: int) -> dict:
    """One module's sampled mutation session in its own copy of the tree; its counts and survivors."""
    path, tests = MODULES[name]
    with tempfile.TemporaryDirectory(prefix=f"mutation-{name}-") as tmp:
        tree = Path(tmp) / "tree"
        copy_tree(tree)
        command = test_command(tests)
        config = tree / "cosmic-ray.toml"
        config.write_text(f'[cosmic-ray]\nmodule-path = "{path}"\ntimeout = {timeout_s}\nexcluded-modules = []\n'
                          f'test-command = "{command}"\n\n[cosmic-ray.distributor]\nname = "local"\n')  # fmt: skip
        session = tree / "session.sqlite"
        env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
        cosmic = [PYTHON, "-m", "cosmic_ray.cli"]
        subprocess.run(cosmic + ["init", str(config), str(session)], cwd=tree, env=env, check=True,
                       capture_output=True)  # fmt: skip
        with sqlite3.connect(session) as db:
            # ordered by place and operator, not by job id (a fresh uuid per init): the same source and
            # seed sample the same mutants, so runs before and after a test change compare like with like
            jobs = db.execute("select job_id, operator_name from mutation_specs order by start_pos_row, "
                              "start_pos_col, operator_name, occurrence").fetchall()  # fmt: skip
            plausible = [job for job, op in jobs if not EXCLUDED_OPERATORS.search(op)]
            keep = set(random.Random(f"{seed}-{name}").sample(plausible, min(per_module, len(plausible))))
            drop = [(job,) for job, _ in jobs if job not in keep]
            db.executemany("delete from mutation_specs where job_id = ?", drop)
            db.executemany("delete from work_items where job_id = ?", drop)
        subprocess.run(cosmic + ["exec", str(config), str(session)], cwd=tree, env=env, capture_output=True)
        with sqlite3.connect(session) as db:
            rows = db.execute("select s.operator_name, s.start_pos_row, lower(r.worker_outcome), lower(r.test_outcome), "
                              "r.diff "
                              "from mutation_specs s join work_results r using (job_id) "
                              "order by s.start_pos_row").fetchall()  # fmt: skip
    survived = [(op, row, diff, equivalent_reason(path, op, diff)) for op, row, _, outcome, diff in rows
                if outcome == "survived"]  # fmt: skip
    counts = {"module": path, "mutants": len(rows), "plausible_total": len(plausible),
              "killed": sum(r[3] == "killed" for r in rows), "survived": sum(why is None for *_, why in survived),
              "equivalent": sum(why is not None for *_, why in survived),
              "timeouts": sum(r[2] == "timeout" for r in rows),
              "incompetent": sum(r[3] == "incompetent" for r in rows)}  # fmt: skip
    judged = counts["killed"] + counts["survived"]
    counts["score"] = round(counts["killed"] / judged, 3) if judged else None
    survivors = [f"### {path}:{row} {op}{'' if why is None else f' (equivalent: {why})'}\n{diff}"
                 for op, row, diff, why in survived]  # fmt: skip
    return {"counts": counts, "survivors": survivors}


def equivalent_reason(path: str, operator: str, diff: str) -> str | None:
    """The reason a surviving mutant is accepted as equivalent, or None (a missing test)."""
    added = [line[1:] for line in diff.splitlines() if line.startswith("+") and not line.startswith("+++")]
    for module, pattern, why in EQUIVALENT:
        if module == path and any(re.search(pattern, line) for line in added):
            return why
    return None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modules", nargs="*", default=list(MODULES), choices=list(MODULES))
    parser.add_argument("--per-module", type=int, default=40, help="mutants sampled per module (seeded)")
    parser.add_argument("--timeout-s", type=float, default=240.0, help="a mutant's test run longer than this is a timeout")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "mutation")
    parser.add_argument("--rescore", action="store_true",
                        help="run nothing: judge OUT's survivors again against EQUIVALENT and rewrite its files")
    parser.add_argument("--recheck", action="store_true",
                        help="run OUT's survivors again against today's tests (the same mutants, before and after)")
    args = parser.parse_args(argv)
    if args.rescore:
        print(rescore(args.out).to_string(index=False))
        return
    if args.recheck:
        table = recheck(args.out, args.jobs, args.timeout_s)
        print(table.to_string(index=False))
        print(f"{(table['outcome'] == 'killed').sum()} of {len(table)} earlier survivors killed now")
        return
    args.out.mkdir(parents=True, exist_ok=True)
    survivors_path = args.out / "survivors.txt"
    survivors_path.write_text("")
    results = {}
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(run_module, name, args.per_module, args.timeout_s, args.seed): name
                   for name in args.modules}  # fmt: skip
        for future in as_completed(futures):
            name = futures[future]
            results[name] = future.result()
            c = results[name]["counts"]
            print(f"mutation: {name:12s} {c['killed']:3d} killed, {c['survived']:3d} survived, {c['equivalent']} "
                  f"equivalent of {c['mutants']} (of {c['plausible_total']} plausible), score {c['score']}",
                  file=sys.stderr, flush=True)  # fmt: skip
            # written as each module finishes: an interrupted run keeps what it has judged
            with survivors_path.open("a") as handle:
                handle.writelines(f"{block}\n\n" for block in results[name]["survivors"])
            write_summary([results[n]["counts"] for n in args.modules if n in results], args.out / "summary.csv")
    table = write_summary([results[n]["counts"] for n in args.modules], args.out / "summary.csv")
    print(table.to_string(index=False))
    print(args.out / "summary.csv")


def recheck_module(path: str, blocks: list[tuple[str, str]], timeout_s: float) -> list[dict]:
    """Each surviving mutant (place, diff) of one module put back into a fresh copy of today's tree and
    judged by today's tests: the same mutants before and after a change to the tests."""
    tests = next(t for p, t in MODULES.values() if p == path)
    rows = []
    with tempfile.TemporaryDirectory(prefix="mutation-recheck-") as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
        control = Path(tmp) / "tree"
        copy_tree(control)  # the unmutated tree must pass, or "killed" would mean nothing
        if subprocess.run(test_command(tests).split(), cwd=control, env={**env, "PYTHONPATH": str(control)},
                          capture_output=True).returncode != 0:  # fmt: skip
            raise SystemExit(f"mutation: the tests of {path} fail without any mutant; fix them first")
        for place, diff in blocks:
            tree = Path(tmp) / "tree"
            shutil.rmtree(tree, ignore_errors=True)
            copy_tree(tree)
            applied = subprocess.run(["patch", "-p1", "--quiet"], cwd=tree, input=diff + "\n", text=True,
                                     capture_output=True)  # fmt: skip
            if applied.returncode != 0:
                rows.append({"mutant": place, "outcome": "does not apply"})
                continue
            try:
                res = subprocess.run(test_command(tests).split(), cwd=tree, env={**env, "PYTHONPATH": str(tree)},
                                     capture_output=True, timeout=timeout_s)  # fmt: skip
                outcome = "survived" if res.returncode == 0 else "killed"
            except subprocess.TimeoutExpired:
                outcome = "timeout"
            rows.append({"mutant": place, "outcome": outcome})
    return rows


def recheck(out: Path, jobs: int, timeout_s: float):
    """Run OUT's surviving (not equivalent) mutants against the tests as they are now; writes recheck.csv."""
    import pandas as pd

    by_module: dict[str, list[tuple[str, str]]] = {}
    for block in (out / "survivors.txt").read_text().split("### ")[1:]:
        head, _, diff = block.partition("\n")
        place, operator = head.split(" ", 2)[:2]
        path = place.rsplit(":", 1)[0]
        if equivalent_reason(path, operator, diff) is None:
            body = diff[diff.index("--- a/"):] if "--- a/" in diff else diff
            by_module.setdefault(path, []).append((f"{place} {operator}", body.rstrip()))
    with ProcessPoolExecutor(jobs) as pool:
        futures = [pool.submit(recheck_module, path, blocks, timeout_s) for path, blocks in by_module.items()]
        rows = [row for future in futures for row in future.result()]
    table = pd.DataFrame(rows, columns=["mutant", "outcome"])
    table.to_csv(out / "recheck.csv", index=False)
    return table


def rescore(out: Path):
    """Re-judge a finished run's survivors against the current ``EQUIVALENT`` (after a survivor was found
    to be equivalent and its reason written down) and rewrite ``summary.csv`` and ``survivors.txt``."""
    import pandas as pd

    table = pd.read_csv(out / "summary.csv")
    table = table[table["module"] != "all"].set_index("module")
    blocks = []
    for block in (out / "survivors.txt").read_text().split("### ")[1:]:
        head, _, diff = block.partition("\n")
        place, operator = head.split(" ", 2)[:2]
        path = place.rsplit(":", 1)[0]
        why = equivalent_reason(path, operator, diff)
        blocks.append((path, f"### {place} {operator}{'' if why is None else f' (equivalent: {why})'}\n{diff.rstrip()}",
                       why is not None))  # fmt: skip
    for path in table.index:
        judged = table.loc[path, "survived"] + table.loc[path, "equivalent"]
        table.loc[path, "equivalent"] = sum(eq for p, _, eq in blocks if p == path)
        table.loc[path, "survived"] = judged - table.loc[path, "equivalent"]
        total = table.loc[path, "killed"] + table.loc[path, "survived"]
        table.loc[path, "score"] = round(table.loc[path, "killed"] / total, 3) if total else None
    (out / "survivors.txt").write_text("".join(f"{text}\n\n" for _, text, _ in blocks))
    return write_summary(table.reset_index().to_dict("records"), out / "summary.csv")


def write_summary(counts: list[dict], path: Path):
    """The per-module table plus an 'all' row (the score over every judged mutant), written to ``path``."""
    import pandas as pd

    table = pd.DataFrame(counts)
    judged = table["killed"].sum() + table["survived"].sum()
    total = {"module": "all", **{k: int(table[k].sum()) for k in ("mutants", "plausible_total", "killed", "survived",
                                                                   "equivalent", "timeouts", "incompetent")},
             "score": round(table["killed"].sum() / judged, 3) if judged else None}  # fmt: skip
    table = pd.concat([table, pd.DataFrame([total])], ignore_index=True)
    table.to_csv(path, index=False)
    return table


if __name__ == "__main__":
    main()
