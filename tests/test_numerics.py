"""The numeric kernels are pinned, so the committed DIRECT-L tables reproduce on this host to the bit.

The independent truth is ``results/fig3_baltazar``: its rls_direct runs were computed on another host
(whose OpenBLAS picked its Sandybridge kernels). Left to its own choice, this host's OpenBLAS takes
another kernel and the same seed's run leaves the committed path within ten observations.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from bodyschema import numerics
from bodyschema.results import COMPACT_DIGITS

REPO = Path(__file__).resolve().parents[1]
FLAGS = "fpu sse2 sse4_1 sse4_2 popcnt xsave avx avx2 fma"


def _cpuinfo(tmp_path, flags=FLAGS, name="cpuinfo"):
    path = tmp_path / name
    path.write_text(f"processor\t: 0\nmodel name\t: Test CPU 9000\nflags\t\t: {flags}\n\n"
                    "processor\t: 1\nmodel name\t: Other CPU\nflags\t\t: fpu\n")  # fmt: skip
    return str(path)


def test_pin_sets_every_kernel_on_an_x86_64_host_that_runs_them(tmp_path):
    environ = {}
    chosen = numerics.pin_kernels(environ, machine="x86_64", cpuinfo=_cpuinfo(tmp_path), modules={})
    assert environ == chosen
    levels = numerics._numpy_levels(numerics.metadata.version("numpy"))
    assert chosen == {"OPENBLAS_CORETYPE": "Sandybridge", "NUMBA_CPU_NAME": "sandybridge", "NUMBA_CPU_FEATURES": "",
                      "NPY_DISABLE_CPU_FEATURES": numerics._NUMPY_ABOVE_BASELINE[levels]}  # fmt: skip
    assert numerics.pin_kernels({}, machine="AMD64", cpuinfo=_cpuinfo(tmp_path), modules={})  # Windows' name


def test_pin_keeps_what_the_user_set(tmp_path):
    environ = {"OPENBLAS_CORETYPE": "Haswell", "NUMBA_CPU_NAME": "skylake"}
    chosen = numerics.pin_kernels(environ, machine="x86_64", cpuinfo=_cpuinfo(tmp_path), modules={})
    assert environ["OPENBLAS_CORETYPE"] == "Haswell" and environ["NUMBA_CPU_NAME"] == "skylake"
    assert set(chosen) == {"NPY_DISABLE_CPU_FEATURES"}  # the user's numba target keeps the host's features too


@pytest.mark.parametrize("case", ["opted_out", "aarch64", "no_avx", "numpy_loaded", "no_cpuinfo"])
def test_pin_sets_nothing_where_it_cannot_hold(tmp_path, case):
    environ = {"BODYSCHEMA_HOST_KERNELS": "1"} if case == "opted_out" else {}
    before = dict(environ)
    flags = FLAGS.replace(" avx ", " ") if case == "no_avx" else FLAGS
    cpuinfo = str(tmp_path / "none") if case == "no_cpuinfo" else _cpuinfo(tmp_path, flags)
    chosen = numerics.pin_kernels(environ, machine="aarch64" if case == "aarch64" else "x86_64", cpuinfo=cpuinfo,
                                  modules={"numpy": object()} if case == "numpy_loaded" else {})  # fmt: skip
    assert chosen == {} and environ == before
    # and the same host without the obstacle is pinned (the case is what stops it)
    assert numerics.pin_kernels({}, machine="x86_64", cpuinfo=_cpuinfo(tmp_path), modules={})


def test_only_one_opts_out(tmp_path):
    for value in ("0", "", "yes"):
        assert numerics.pin_kernels({"BODYSCHEMA_HOST_KERNELS": value}, machine="x86_64", cpuinfo=_cpuinfo(tmp_path),
                                    modules={})  # fmt: skip


def _host_runs_pinned() -> bool:
    return numerics._REQUIRED_FLAGS <= numerics._cpu_info()[1]


@pytest.mark.parametrize(("version", "levels"), [("2.4.6", True), ("2.4.0", True), ("3.0.1", True),
                                                  ("2.3.5", False), ("1.26.4", False), ("2.10.0", True)])  # fmt: skip
def test_numpy_names_its_avx512_targets_by_level_from_2_4(version, levels):
    assert numerics._numpy_levels(version) is levels


def test_cpu_info_reads_the_first_processor(tmp_path):
    model, flags = numerics._cpu_info(_cpuinfo(tmp_path))
    assert model == "Test CPU 9000" and flags == frozenset(FLAGS.split())
    assert numerics._cpu_info(str(tmp_path / "missing")) == ("", frozenset())


def test_only_openblas_pools_have_a_core_type():
    pools = [{"internal_api": "openblas", "architecture": "Sandybridge"}, {"internal_api": "mkl", "architecture": "x"},
             {"internal_api": "openmp"}, {"internal_api": "blis", "architecture": "zen"},
             {"internal_api": "openblas", "architecture": "Sandybridge"}, {"internal_api": "openblas"}]  # fmt: skip
    assert numerics.openblas_cores(pools) == ["?", "Sandybridge"]  # one entry per kernel; an unnamed one is '?'
    assert numerics.openblas_cores([{"internal_api": "mkl", "architecture": "x"}]) == []


def _fresh_python(code: str, **env) -> str:
    clean = {k: v for k, v in os.environ.items() if k not in
             ("OPENBLAS_CORETYPE", "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NPY_DISABLE_CPU_FEATURES")}  # fmt: skip
    result = subprocess.run([sys.executable, "-c", code], env={**clean, **env}, capture_output=True, text=True,
                            cwd=REPO, check=True)  # fmt: skip
    return result.stdout


needs_pinnable_host = pytest.mark.skipif(sys.platform != "linux" or not _host_runs_pinned(),
                                         reason="the kernels are pinned on x86-64 Linux with AVX")  # fmt: skip


@needs_pinnable_host
def test_importing_bodyschema_first_pins_what_the_libraries_then_choose():
    facts = json.loads(_fresh_python("import json, bodyschema.numerics as n; print(json.dumps(n.platform_facts()))"))
    assert facts["kernels"]["openblas"] == ["Sandybridge"]  # numpy's and scipy's OpenBLAS alike
    assert facts["kernels"]["numba_cpu"] == "sandybridge" and facts["kernels"]["numba_features"] == ""
    assert facts["kernels"]["numpy_simd"] == []  # numpy's baseline loops only, on this host too
    assert facts["versions"]["numpy"] == numerics.metadata.version("numpy") and facts["machine"] == "x86_64"
    # imported after numpy it can no longer choose for OpenBLAS, so it pins nothing (not half the kernels)
    late = _fresh_python("import os, numpy, bodyschema; print(sorted(k for k in os.environ if k in "
                         "('OPENBLAS_CORETYPE', 'NUMBA_CPU_NAME', 'NPY_DISABLE_CPU_FEATURES')))")  # fmt: skip
    assert late.strip() == "[]"


def _fig3_run(tmp_path, name, seed, steps=30, **env):
    out = tmp_path / name
    code = "from bodyschema.runner import cli; cli()"
    _fresh_python(f"import sys; sys.argv = ['bodyschema-run', 'experiment=fig3_baltazar', 'method=rls_direct', "
                  f"'seed={seed}', 'steps={steps}', 'progress=false', 'hydra.run.dir={out}']; {code}", **env)  # fmt: skip
    return pd.read_csv(out / "metrics.csv"), json.loads((out / "complete.json").read_text())


@needs_pinnable_host
def test_the_committed_direct_l_runs_reproduce_and_would_not_on_the_host_kernels(tmp_path):
    committed = pd.read_csv(REPO / "results" / "fig3_baltazar" / "metrics.csv.xz")
    committed = committed[(committed.method == "rls_direct") & (committed.seed == 5) & (committed.step <= 30)]
    columns = ["robot_time_s", "orient_err_deg", "loc_err_m", "pred_err_m"]
    rerun, marker = _fig3_run(tmp_path, "pinned", seed=5)
    assert marker["platform"]["kernels"]["openblas"] == ["Sandybridge"]
    rounded = rerun[columns].map(lambda v: float(f"{v:.{COMPACT_DIGITS}g}"))
    assert rerun.step.tolist() == committed.step.tolist() == [0, 10, 20, 30]
    assert rounded.to_numpy().tolist() == committed[columns].to_numpy().tolist()  # every value, to the digit kept
    # either of this host's own choices (an AMD EPYC's: OpenBLAS Haswell; numba for Haswell with the host's
    # FMA) makes another first selection: robot time measured 0.086, 0.159 and 0.269 s off after 10, 20, 30
    for name, env, kernel, chosen in [("openblas", {"OPENBLAS_CORETYPE": "Haswell"}, "openblas", ["Haswell"]),
                                      ("numba", {"NUMBA_CPU_NAME": "haswell"}, "numba_cpu", "haswell")]:  # fmt: skip
        other, marker = _fig3_run(tmp_path, name, seed=5, **env)
        assert marker["platform"]["kernels"][kernel] == chosen
        moved = abs(other.robot_time_s.to_numpy()[1:] - committed.robot_time_s.to_numpy()[1:])
        assert (moved > 0.04).all(), (name, moved)



def _finished(tmp_path, name, platform):
    folder = tmp_path / name
    folder.mkdir()
    marker = {"config_sha256": "0" * 64} | ({} if platform is None else {"platform": platform})
    (folder / "complete.json").write_text(json.dumps(marker))
    return folder


def _platform(openblas="Sandybridge", cpu="AMD EPYC", numpy="2.4.6"):
    return {"machine": "x86_64", "cpu": cpu, "host_cpu": "znver3", "python": "3.11.7", "versions": {"numpy": numpy},
            "kernels": {"openblas": [openblas], "numba_cpu": "sandybridge", "numba_features": "", "numpy_simd": []}}  # fmt: skip


def test_collect_counts_each_platform_and_warns_only_when_kernels_or_versions_differ(tmp_path, capsys):
    from bodyschema.collect import _write_platforms, platforms

    same = [_finished(tmp_path, f"a{i}", _platform(cpu=cpu)) for i, cpu in enumerate(["AMD EPYC", "AMD EPYC", "Intel Xeon"])]
    found = platforms(same)
    assert [(p["cpu"], p["runs"]) for p in found] == [("AMD EPYC", 2), ("Intel Xeon", 1)]  # most runs first
    path = _write_platforms(same, tmp_path)
    assert json.loads(path.read_text()) == found and capsys.readouterr().err == ""  # another CPU, the same kernels
    for name, platform in [("haswell", _platform(openblas="Haswell")), ("numpy", _platform(numpy="2.3.5")), ("old", None)]:
        jobs = same + [_finished(tmp_path, name, platform)]
        _write_platforms(jobs, tmp_path)
        err = capsys.readouterr().err
        assert "warning: the 4 runs were computed with 2 different sets of kernels or library versions" in err, name
    assert platforms([tmp_path / "old"]) == [{"unrecorded": True, "runs": 1}]


def test_the_report_says_what_computed_each_folder(tmp_path):
    from bodyschema.collect import _write_platforms
    from bodyschema.report import provenance_table

    for name in ("pinned", "before", "figures"):
        (tmp_path / "results" / name).mkdir(parents=True)
    jobs = [_finished(tmp_path, "j0", _platform()), _finished(tmp_path, "j1", None)]
    _write_platforms(jobs, tmp_path / "results" / "pinned")
    assert provenance_table(tmp_path / "results") == [
        "| before | not recorded | | |",
        "| pinned | OpenBLAS Sandybridge, numba sandybridge, numpy baseline | numpy 2.4.6 | 1 |",
        "| pinned | not recorded | | 1 |",
    ]  # figures/ holds no tables; a run without a platform is counted as not recorded
