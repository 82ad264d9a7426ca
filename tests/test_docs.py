"""The documentation cannot rot: every command shown in README.md and docs/ runs, shown output matches,
every example script runs and does what it says, every relative link resolves, the reference lists
every config option and key, and nothing points outside the repository."""

import dataclasses
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from bodyschema import config

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: Commands shown but not run here, each with the reason.
NOT_RUN = {
    "make ": "Makefile targets: CI runs `make test`, and scripts/check_wheel.sh runs `make run`'s smoke sweep",
    "pip install": "would change the test environment; the extras are installed by the test extra or by hand",
    "hydra/launcher=slurm": "needs a Slurm cluster; the same plugin runs in test_sweeps.py via submitit_local",
}
#: Speed caps applied to every bodyschema-run command (the behaviour shown is the same, only shorter).
MAX_STEPS = 5


def _blocks(page: Path) -> list[tuple[str, str]]:
    """(language, text) of each fenced code block."""
    return re.findall(r"^```([a-z]*)\n(.*?)^```", page.read_text(), flags=re.S | re.M)


def _shell_commands(page: Path) -> list[tuple[str, list[str] | None]]:
    """(command, shown output lines or None) of the shell blocks of a page, in order.

    A block with ``$ `` prompts shows output after each command; otherwise each line (with ``\\``
    continuations joined, ``  # comments`` dropped) is a command."""
    found = []
    for language, text in _blocks(page):
        if language not in ("", "sh", "bash", "console"):
            continue
        lines = text.replace("\\\n", " ").splitlines()
        if any(line.startswith("$ ") for line in lines):
            for line in lines:
                if line.startswith("$ "):
                    found.append((line[2:].strip(), []))
                elif found and found[-1][1] is not None:
                    found[-1][1].append(line)
        else:
            found += [(re.split(r"\s{2,}#", line)[0].strip(), None) for line in lines if line.strip()]
    return [(c, out) for c, out in found if c and not c.startswith("#")]


def _speed_caps(args: list[str]) -> list[str]:
    """Cap a bodyschema-run command's length: steps <= MAX_STEPS, one seed per sweep, fewer held-out."""
    if not args or args[0] != "bodyschema-run" or any(a in ("--help", "-sc") for a in args):
        return args
    capped = []
    for arg in args:
        key, _, value = arg.partition("=")
        if key == "steps" and value.isdigit():
            arg = f"steps={min(int(value), MAX_STEPS)}"
        if key == "seed" and value.startswith("range("):
            arg = "seed=range(0,1)"
        capped.append(arg)
    keys = {a.partition("=")[0] for a in capped}
    capped += [] if "steps" in keys else [f"steps={MAX_STEPS}"]
    capped += [] if "n_heldout" in keys else ["n_heldout=20"]
    if "-m" in capped:
        capped += [] if "seed" in keys else ["seed=0"]
        capped += ["hydra.launcher.n_jobs=2"]
    return capped


def _workdir(tmp_path: Path) -> Path:
    """A fresh folder with the files the pages refer to: examples/, a robot file, a Panda URDF."""
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    shutil.copy(ROOT / "tests" / "data" / "two_link.yaml", tmp_path / "my_robot.yaml")
    robots_dir = "lib/python3*/site-packages/cmeel.prefix/share/example-robot-data/robots"  # the test extra's
    panda = next(Path(sys.prefix).glob(f"{robots_dir}/panda_description/urdf/panda.urdf"))
    shutil.copy(panda, tmp_path / "panda.urdf")
    return tmp_path


def _run(command: str, cwd: Path, cap: bool = True) -> subprocess.CompletedProcess:
    env_path = f"{BIN}:{subprocess.os.environ['PATH']}"
    if command.startswith("eval "):  # shell completion: install it in bash and ask it
        script = f'{command}; COMP_LINE="bodyschema-run rob" COMP_POINT=18 COMP_CWORD=1; hydra_bash_completion; ' \
                 'echo "${COMPREPLY[@]}"'  # fmt: skip
        return subprocess.run(["bash", "-c", script], cwd=cwd, capture_output=True, text=True, timeout=120,
                              env={**subprocess.os.environ, "PATH": env_path}, check=False)  # fmt: skip
    args = _speed_caps(shlex.split(command)) if cap else shlex.split(command)
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={**subprocess.os.environ, "PATH": env_path}, check=False)  # fmt: skip


@pytest.mark.slow  # runs every shown command: about a minute (CI runs the slow tests)
@pytest.mark.parametrize("page", PAGES, ids=[p.name if p.parent == ROOT else f"docs/{p.name}" for p in PAGES])
def test_every_shown_command_runs(page, tmp_path):
    cwd = _workdir(tmp_path)
    ran = 0
    for command, shown in _shell_commands(page):
        if any(marker in command for marker in NOT_RUN):
            continue
        assert command.startswith(("bodyschema-", "eval ")), f"{page.name}: unexpected command {command!r}"
        res = _run(command, cwd, cap=not shown)  # a command whose output is shown runs exactly as shown
        expect_error = bool(shown) and shown[0].startswith("bodyschema-run: error:")
        assert (res.returncode == 2) if expect_error else (res.returncode == 0), \
            f"{page.name}: {command}\n{res.stdout[-1500:]}\n{res.stderr[-1500:]}"  # fmt: skip
        if command.startswith("eval "):
            assert "robot=" in res.stdout, res.stderr
        if shown:  # the page shows this command's output: it must be what the command prints
            printed = [line for line in (res.stdout + res.stderr).splitlines() if line.strip()]
            assert printed == [line for line in shown if line.strip()], f"{page.name}: {command}"
        ran += 1
    python_blocks = [text for language, text in _blocks(page) if language == "python"]
    for text in python_blocks:
        compile(text, f"{page.name} python block", "exec")  # fragments (free names) must at least parse
    if page.name == "tutorial.md":  # its Python block runs in the folder its commands filled
        res = subprocess.run([sys.executable, "-c", python_blocks[0] + "\nprint(learned.n_joints)"], cwd=cwd,
                             capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
        assert res.returncode == 0 and res.stdout.strip() == "4", res.stderr
    assert ran == sum(not any(m in c for m in NOT_RUN) for c, _ in _shell_commands(page))


def test_pages_with_commands_run_some():
    """The parser finds the commands (a broken parser would make the test above pass vacuously)."""
    counts = {p.relative_to(ROOT).as_posix(): len(_shell_commands(p)) for p in PAGES}
    assert counts["README.md"] >= 10 and counts["docs/tutorial.md"] == 4 and counts["docs/howto.md"] >= 12
    readme = dict(_shell_commands(ROOT / "README.md"))
    assert readme["bodyschema-run steps=200 hydra.run.dir=outputs/default"][0] == "outputs/default/metrics.csv"


def test_speed_caps():
    assert _speed_caps(["bodyschema-run", "steps=2000", "seed=3"]) == ["bodyschema-run", "steps=5", "seed=3",
                                                                      "n_heldout=20"]  # fmt: skip
    assert _speed_caps(["bodyschema-run", "-m", "experiment=x"])[-3:] == ["n_heldout=20", "seed=0",
                                                                        "hydra.launcher.n_jobs=2"]  # fmt: skip
    assert _speed_caps(["bodyschema-run", "-m", "seed=range(0,20)"])[2] == "seed=range(0,1)"
    assert _speed_caps(["bodyschema-run", "steps=all"])[1] == "steps=all"


@pytest.mark.parametrize("script", sorted((ROOT / "examples").glob("*.py")), ids=lambda p: p.name)
def test_example_runs_and_does_what_it_says(script, tmp_path):
    res = subprocess.run([sys.executable, str(script), str(tmp_path / "out")], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300, check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    if script.name == "learner_loop.py":
        before, after = map(float, re.search(r"error: ([\d.]+) deg before, ([\d.]+) deg after", res.stdout).groups())
        assert after < before / 3  # 10° / 3 cm off -> measured 5.99° before, 1.30° after 100 observations
    if script.name == "your_robot.py":
        nominal, learned = map(float, re.search(r"nominal URDF ([\d.]+) mm, learned ([\d.]+) mm", res.stdout).groups())
        assert learned < 1.3 * 1.6  # within 30 % of the 1 mm tracker's noise floor (measured 1.85 mm)
        assert nominal > 3 * learned and "re-import differs by 0.0e+00 m" in res.stdout


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_relative_link_resolves():
    broken = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if target.startswith(("http://", "https://", "mailto:")):
                continue
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            if not file.exists():
                broken.append(f"{page.name}: {target}")
            elif anchor and file.suffix == ".md":
                headings = re.findall(r"^#+ (.+)$", file.read_text(), flags=re.M)
                if anchor not in {_slug(h) for h in headings}:
                    broken.append(f"{page.name}: {target} (no such heading)")
    assert broken == []


#: References to the workspace outside the repository (spelled in pieces so that this file is not one).
OUTSIDE_REFERENCES = ("../" + "shared", "SPEC" + " §")


def test_nothing_refers_outside_the_repository():
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    offenders, scanned = [], 0
    for name in tracked.splitlines():
        path = ROOT / name
        if path.suffix in (".py", ".md", ".yaml", ".toml", ".txt", ".sh", ""):
            text = path.read_text(errors="ignore") if path.is_file() else ""
            scanned += 1
            if any(needle in text for needle in OUTSIDE_REFERENCES):
                offenders.append(name)
    assert scanned > 80 and offenders == []


def test_reference_lists_every_option_and_key():
    reference = (ROOT / "docs" / "reference.md").read_text()
    ticked = set(re.findall(r"`([^`]+)`", reference))
    words = {w for t in ticked for w in re.split(r"[\s.=,()\[\]]+", t) if w}
    missing = []
    for group in ("robot", "estimator", "selector", "noise", "init", "camera", "sensor", "head", "world", "compliance",
                  "method", "setup", "experiment"):  # fmt: skip
        for option in sorted((ROOT / "conf" / group).glob("*.yaml")):
            if option.stem not in ticked:
                missing.append(f"{group}={option.stem}")
            doc = yaml.safe_load(option.read_text()) or {}
            node = doc.get(group, doc) if group == "world" else doc
            if group in ("method", "setup", "experiment"):
                continue
            for key in node:
                if key not in ("name", "_target_", "defaults") and key not in words:
                    missing.append(f"{group}.{key}")
            for key in (node.get("criterion_params") or {}) if isinstance(node, dict) else ():
                if key not in words:
                    missing.append(f"selector.criterion_params.{key}")
    for cls in (config.RunConfig, config.RobotConfig, config.NoiseConfig, config.InitConfig, config.CameraConfig,
                config.WorldConfig, config.ConvergedConfig, config.HeadConfig, config.ComplianceConfig,
                config.WorldComplianceConfig, config.PyBulletWorldConfig):  # fmt: skip
        for field in dataclasses.fields(cls):
            if field.name not in ("name", "estimator", "selector", "robot", "noise", "init", "camera", "world",
                                  "converged", "head", "compliance") and field.name not in words:  # fmt: skip
                missing.append(f"{cls.__name__}.{field.name}")
    assert missing == []


def test_every_test_the_readme_names_exists():
    """Each test named in README's claims table (`file.py::name`, or a bare `test_…` for the same file as
    the name before it in that row) is a test function of that file."""
    import re

    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("| claim | held by |") : readme.index("keeps this table honest")]
    named = 0
    for row in table.splitlines()[2:]:
        if not row.startswith("|"):
            continue
        current = None
        for token in re.findall(r"`([^`]+)`", row.split("|")[2]):
            if "::" in token:
                current, token = token.split("::")
            if not token.startswith("test_"):
                continue
            assert current is not None, row
            source = (ROOT / "tests" / current).read_text()
            assert re.search(rf"^def {re.escape(token)}\(", source, re.M), f"{current}::{token}"
            named += 1
    assert named >= 70, named  # the parser found the table
