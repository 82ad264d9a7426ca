#!/usr/bin/env bash
# Build the wheel, install it into a clean venv and run the product from outside the source tree:
# catches a package or config file that an editable install would hide (the source tree is never on
# sys.path here). Usage: scripts/check_wheel.sh [PYTHON] (an interpreter with the dependencies: .venv/bin/python)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
python="${1:-python3}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
echo "check_wheel: building the wheel"
"$python" -m pip wheel -q --no-deps -w "$work/dist" "$root" 2>&1 | grep -v '^WARNING: Location' || true
echo "check_wheel: installing it into a clean venv ($work/venv)"
"$python" -m venv "$work/venv"
# The dependencies come from the calling interpreter's site-packages, added as a plain path (its .pth
# files, the editable install's finder among them, are not run): the wheel is the only bodyschema there.
deps="$("$python" -c 'import numpy, os; print(os.path.dirname(os.path.dirname(numpy.__file__)))')"
site="$("$work/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
echo "$deps" > "$site/_bodyschema_dependencies.pth"
"$work/venv/bin/python" -m pip install -q --no-deps "$work"/dist/bodyschema-*.whl 2>&1 | grep -v '^WARNING: Location' || true
cd "$work"  # not the source tree: only the installed package can be imported
"$work/venv/bin/python" - <<'PY'
import bodyschema, sys
assert "site-packages" in bodyschema.__file__, f"imported from the source tree: {bodyschema.__file__}"
print("check_wheel: bodyschema imported from", bodyschema.__file__)
PY
bin="$work/venv/bin"
echo "check_wheel: a two-job sweep, collect, plot (the full smoke sweep is tests/test_sweeps.py's)"
"$bin/bodyschema-run" -m robot=baltazar4 selector=random,direct steps=5 n_heldout=20 hydra.sweep.dir=sweep progress=false \
  > run.log 2>&1 || { cat run.log; exit 1; }
"$bin/bodyschema-collect" sweep --out collected
"$bin/bodyschema-plot" collected/metrics.csv --out collected/smoke
test -s collected/smoke.png
# the help text to a file first: grep -q stops reading at its first match, and the writer's broken pipe
# would fail the pipeline
"$bin/bodyschema-run" --help > help.txt
grep -q "setup" help.txt || { echo "check_wheel: --help lists no groups"; exit 1; }
echo "check_wheel: ok"
