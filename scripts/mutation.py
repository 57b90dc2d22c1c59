"""Mutation testing of the numerical core with mutmut, and its per-module scores.

mutmut's settings are in pyproject.toml (``[tool.mutmut]``).  Each module is run on its own, with the
narrowest test selection that covers it (:data:`MODULES`), in a staging directory of its own
(git-ignored) where ``lpv_model_server/`` links to the package and ``tests/`` to the test tree, so
that the mutated copy (``<staging>/mutants/``) is what the tests import:

* ``.mutation/<module>/`` with the working tree's tests (the default);
* ``.mutation-<rev>/<module>/`` with the tests of a git revision (``--base REV``: the score of an
  older suite on today's code, e.g. before tests were added).

The staging directory's ``pyproject.toml`` is the project's with ``[tool.mutmut]``'s
``only_mutate`` and ``pytest_add_cli_args_test_selection`` set to the module and its tests; mutmut
keeps, per mutant, only the tests of that selection that reach the mutated function.  Results are
kept in the staging directory: a run tests only the mutants not yet tested, so an interrupted run
resumes; each run (and ``--report``) also keeps the verdicts in ``scripts/mutation_results/<selection>.json``
(committed), from which a new machine's staging directory starts (functions changed since are tested again,
every survivor is tried again); ``--retest-survivors`` tests the survivors again (after adding tests), and
``--survivors-of REV`` tests, with the working tree's tests, only the mutants that survived the suite
of REV (a suite that gains tests kills a superset), reporting the scores of both suites.  The
NumPy Hinf code is the one mutated, so the tests run with ``LPV_MODEL_SERVER_JIT=0`` (the compiled
kernels are checked against it in tests/core/test_hinf_kernels.py, which is not part of the run).
Survivors are listed with ``--report --survivors`` and shown with
``cd <staging>/<module> && ../../.venv/bin/mutmut show NAME``.

mutmut's map of tests to functions is collected again whenever the module or a test file it can run changed (then the
survivors are tried again), and each mutant runs only the tests that execute its statement
(scripts/mutation_lines.py; ``--all-tests``: every test of its function).  :data:`SECOND` selections test a
module's survivors again in another configuration (``norms-compiled``: the compiled Hinf kernels on;
``gridding-cluster``: the tests of the cluster path's pieces).
"""

from __future__ import annotations

import argparse
import fnmatch
import hashlib
import json
import os
import re
import subprocess
import sys
import tarfile
import time
import tomllib
from collections import Counter
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The kept results of each selection (``<selection>.json``, in git): a new machine's staging directory starts
#: from them (:func:`restore_results`), so that a run resumes across machines instead of starting again.
STORE = ROOT / "scripts" / "mutation_results"
#: Each core module and the narrowest test selection that covers it (pytest arguments: paths relative
#: to the root, and options such as "-k"):
#: the files whose tests call the module directly, so that a surviving mutant costs seconds, not the
#: whole suite.  A test file outside a module's selection may kill more of its mutants; the score is
#: that of this selection.
MODULES: dict[str, tuple[str, ...]] = {
    "alignment": ("tests/core/test_alignment.py", "tests/core/test_alignment_nd.py", "tests/core/test_options.py",
                  "tests/core/test_sigma_references.py"),
    # The compiled Hinf kernels are not mutated (numba code), so norms' tests run on the NumPy path
    # only: "-k" drops their "compiled" variants (10 s of 25 s, a numba compilation in each child).
    "norms": ("tests/core/test_norms.py", "tests/core/test_sigma_references.py", "-k", "not compiled"),
    "parameter_grid": ("tests/core/test_parameter_grid.py", "tests/core/test_parameter_grid_properties.py",
                       "tests/io/test_io_nd.py"),
    "gridding": ("tests/core/test_gridding.py", "tests/core/test_gridding_nd.py", "tests/core/test_boundaries.py",
                 "tests/core/test_sigma_references.py", "tests/core/test_options.py"),
    "modal": ("tests/core/test_modal.py", "tests/core/test_modal_blocks.py", "tests/io/test_io_mode_names.py"),
    "reduction": ("tests/core/test_reduction.py", "tests/core/test_reduction_edges.py", "tests/core/test_boundaries.py",
                  "tests/core/test_sigma_references.py", "tests/core/test_options.py"),
    # The N-D schedule (LpvGrid._evaluate_cell) is tested with the parameter grid, against scipy.
    "schedule": ("tests/core/test_schedule.py", "tests/core/test_schedule_edges.py", "tests/core/test_serving.py",
                 "tests/io/test_io_grid_file.py", "tests/io/test_io_nd.py", "tests/core/test_parameter_grid.py",
                 "tests/core/test_parameter_grid_properties.py"),
    "simulate": ("tests/core/test_simulate.py", "tests/core/test_simulate_edges.py"),
}
#: Second selections: the survivors of a module's selection above tested again in another configuration,
#: name -> (module, pytest arguments, environment).  norms' compiled Hinf path (the Python side of the
#: numba kernels: ``_CompiledResponse``, ``_compiled_square_eigenvalues``, the compiled branch of
#: ``_hinf_shifted``) runs only with the kernels on: in the ``[compiled]`` variants of the norm tests and in
#: tests/core/test_hinf_kernels.py.  Its row in the report is that of the module, both selections together.
SECOND: dict[str, tuple[str, tuple[str, ...], dict[str, str]]] = {
    "norms-compiled": ("norms", ("tests/core/test_norms.py", "tests/core/test_hinf_kernels.py",
                                 "-k", "compiled or test_hinf_kernels"), {"LPV_MODEL_SERVER_JIT": "1"}),
    # gridding's cluster path (never reached in process: ``executor.remote`` is false and ``depth`` is None):
    # the task functions a worker runs, the model-free copies they are sent, the profiles cut at a depth and the
    # screening of many spans at once, called directly in the mutated process.
    "gridding-cluster": ("gridding", ("tests/core/test_gridding_stages.py",), {}),
}
#: mutmut's exit codes (mutmut/stats.py): 1 and 3 killed, 0 survived, 5 and 33 no test reaches the
#: mutant, 36 and the CPU-limit signals timeout (counted as killed), None not yet tested.
KILLED = {1, 3}
TIMEOUT = {36, 24, -24, 152, 255}
NO_TESTS = {5, 33}


def staging(base: str | None, module: str) -> Path:
    """The staging directory of ``module``, created or refreshed (links, its ``pyproject.toml``; the
    tests of ``base`` exported once)."""
    if base is None:
        top = ROOT / ".mutation"
        top.mkdir(exist_ok=True)
        _link(top / "tests", Path("../tests"))
    else:
        rev = subprocess.run(["git", "rev-parse", "--short", base], cwd=ROOT, check=True, capture_output=True,
                             text=True).stdout.strip()
        top = ROOT / f".mutation-{rev}"
        top.mkdir(exist_ok=True)
        if not (top / "tests").is_dir():
            tar = subprocess.run(["git", "archive", rev, "tests"], cwd=ROOT, check=True, capture_output=True).stdout
            with tarfile.open(fileobj=BytesIO(tar)) as tf:
                tf.extractall(top, filter="data")
    work = top / module
    work.mkdir(exist_ok=True)
    _link(work / "tests", Path("../tests"))
    _link(work / "lpv_model_server", Path("../../lpv_model_server/lpv_model_server"))
    text = _pyproject(module)
    target = work / "pyproject.toml"
    if target.is_symlink():
        target.unlink()
    if not target.exists() or target.read_text() != text:
        target.write_text(text)
    return work


def _digest(work: Path) -> str:
    """A digest of the staging ``work``'s module source and of the tests its selection can run: the test files
    and directories of the selection, and every file of the test tree that is not a test module (conftest.py,
    the shared references); a test file outside the selection is never collected."""
    digest = hashlib.sha256(_source(work.name).read_bytes())
    tests = (work / "tests").resolve()
    chosen = [(ROOT / arg).resolve() for arg in _selection(work.name) if (ROOT / arg).exists()]
    for path in sorted(tests.rglob("*.py")):
        if path.name.startswith("test_") and not any(path == c or c in path.parents for c in chosen):
            continue
        digest.update(path.relative_to(tests).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _refresh_stats(work: Path, digest: str) -> bool:
    """Drop mutmut's map of tests to functions when the module or the test tree changed since it was made.

    mutmut collects the map once and afterwards only for tests it has not seen: a function added to
    the module, or a test changed to call another function, would keep no (or too few) tests, and its
    mutants would be reported as "no test reaches it" or as survivors.  Returns whether it was dropped.
    """
    marker = work / "stats-source.sha256"
    stats = work / "mutants" / "mutmut-stats.json"
    if stats.is_file() and marker.is_file() and marker.read_text() == digest:
        return False
    stats.unlink(missing_ok=True)
    marker.write_text(digest)
    return True


def _line_map(work: Path, digest: str, env: dict[str, str]) -> tuple[Path, bool]:
    """The map of which tests execute which lines of the module (scripts/mutation_lines.py), recorded
    with one clean run of the selection when the module or the tests changed, and whether it was."""
    out = work / "lines.json"
    marker = work / "lines-source.sha256"
    if out.is_file() and marker.is_file() and marker.read_text() == digest:
        return out, False
    start = time.monotonic()
    subprocess.run(["nice", "-n", "10", str(ROOT / ".venv/bin/python"), "-m", "pytest", "--rootdir=.", "-q",
                    "-p", "no:cacheprovider", "-p", "mutation_lines", *_selection(work.name)], cwd=work, check=True,
                   env=dict(env, LPV_MUTATION_RECORD=str(out), LPV_MUTATION_MODULE=module_of(work.name)),
                   stdout=subprocess.DEVNULL)
    marker.write_text(digest)
    print(f"[mutation] {work.name}: line map recorded in {time.monotonic() - start:.0f} s", file=sys.stderr)
    return out, True


def module_of(name: str) -> str:
    """The core module of a selection's ``name`` (:data:`MODULES` or :data:`SECOND`)."""
    return SECOND[name][0] if name in SECOND else name


def _source(name: str) -> Path:
    return ROOT / "lpv_model_server" / "lpv_model_server" / f"{module_of(name)}.py"


def _selection(name: str) -> list[str]:
    """pytest's arguments for the tests of the selection ``name``."""
    if name in SECOND:
        return list(SECOND[name][1])
    return [*MODULES[name], "--ignore=tests/core/test_hinf_kernels.py"]


def _pyproject(module: str) -> str:
    """The project's ``pyproject.toml`` with ``[tool.mutmut]`` narrowed to ``module`` and its tests."""
    text = (ROOT / "pyproject.toml").read_text()
    settings = dict(tomllib.loads(text)["tool"]["mutmut"])
    settings["only_mutate"] = [f"lpv_model_server/{module_of(module)}.py"]
    settings["pytest_add_cli_args_test_selection"] = _selection(module)
    # JSON strings, lists and booleans are TOML values.
    section = "[tool.mutmut]\n" + "".join(f"{key} = {json.dumps(value)}\n" for key, value in settings.items())
    start = re.search(r"^\[tool\.mutmut\]\s*$", text, re.MULTILINE)
    if start is None:
        raise RuntimeError("pyproject.toml: no [tool.mutmut] section")
    end = re.compile(r"^\[", re.MULTILINE).search(text, start.end())
    return text[:start.start()] + section + ("\n" + text[end.start():] if end else "")


def _link(path: Path, target: Path) -> None:
    if path.is_symlink() and Path(os.readlink(path)) == target:
        return
    if path.is_symlink():
        path.unlink()
    path.symlink_to(target)


def results(work: Path) -> dict[str, dict[str, int | None]]:
    """``selection -> {mutant name -> exit code}`` from the result file of the selection's staging ``work``."""
    meta = _meta_path(work)
    return {work.name: _read_meta(meta)} if meta.is_file() else {}


def _meta_path(work: Path) -> Path:
    return work / "mutants" / "lpv_model_server" / f"{module_of(work.name)}.py.meta"


def save_results(work: Path, store: Path = STORE) -> Path | None:
    """Keep the verdicts of the staging ``work``'s selection in ``store/<selection>.json`` (in git): per
    mutant its exit code (untested ones left out) and per function mutmut's hash of its code, by which mutmut
    tells the functions changed since (their mutants are tested again)."""
    meta = _meta_path(work)
    if not meta.is_file():
        return None
    data = json.loads(meta.read_text())
    prefix = f"lpv_model_server.{module_of(work.name)}."
    kept = {"selection": work.name, "functions": dict(sorted(data["hash_by_function_name"].items())),
            "exit_codes": {k.removeprefix(prefix): c for k, c in sorted(data["exit_code_by_key"].items())
                           if c is not None}}
    store.mkdir(exist_ok=True)
    target = store / f"{work.name}.json"
    tmp = target.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(kept, indent=0, ensure_ascii=False) + "\n")
    tmp.replace(target)
    return target


def restore_results(work: Path, store: Path = STORE) -> bool:
    """Start the staging ``work`` (without results yet) from the kept verdicts of its selection, if any.

    mutmut then keeps the verdicts of the functions whose hash is unchanged and tests the others' mutants;
    every survivor is tried again (a new staging directory has no test map: :func:`_refresh_stats`).  A kept
    kill is not re-checked: it stands as long as the tests that made it do."""
    meta, kept_file = _meta_path(work), store / f"{work.name}.json"
    if meta.exists() or not kept_file.is_file():
        return False
    kept = json.loads(kept_file.read_text())
    prefix = f"lpv_model_server.{module_of(work.name)}."
    meta.parent.mkdir(parents=True, exist_ok=True)
    meta.write_text(json.dumps({"exit_code_by_key": {prefix + k: c for k, c in kept["exit_codes"].items()},
                                "hash_by_function_name": kept["functions"], "type_check_error_by_key": {},
                                "durations_by_key": {}, "estimated_durations_by_key": {}}))
    return True


def _read_meta(path: Path) -> dict[str, int | None]:
    """One result file; a running mutmut rewrites them, so a partial read is tried again."""
    for _ in range(50):
        try:
            codes: dict[str, int | None] = json.loads(path.read_text())["exit_code_by_key"]
            return codes
        except json.JSONDecodeError:
            time.sleep(0.1)
    raise RuntimeError(f"{path}: not a complete mutmut result file")


#: The list of surviving mutants and their reasons; a selection's survivors are machine-readable there when it has
#: a fenced block ```` ```mutants SELECTION ```` of lines ``KIND: NAME ...`` (mutmut's names without the module
#: prefix, or fnmatch patterns; ``#`` starts a comment).  Equivalent and unreachable ones leave the denominator
#: of the non-equivalent score; those within the tolerance and the open ones stay survivors.
CLASSIFIED = ROOT / "scripts" / "mutation_equivalent.md"
KINDS = ("equivalent", "unreachable", "tolerance", "open")


def classified(selection: str) -> list[tuple[str, str]] | None:
    """``(kind, pattern)`` of the selection's block in :data:`CLASSIFIED`, or ``None`` without one."""
    block = re.search(rf"^```mutants {re.escape(selection)}\n(.*?)^```", CLASSIFIED.read_text(),
                      re.MULTILINE | re.DOTALL)
    if block is None:
        return None
    out = []
    for line in block.group(1).splitlines():
        kind, _, names = line.split("#", 1)[0].partition(":")
        if kind.strip() not in KINDS:
            if kind.strip():
                raise ValueError(f"{CLASSIFIED.name}: unknown kind {kind.strip()!r} in the block of {selection}")
            continue
        out += [(kind.strip(), name) for name in names.split()]
    return out


def kind_of(name: str, patterns: list[tuple[str, str]]) -> str | None:
    """The kind of the first pattern matching the mutant ``name`` (``module.mutant``), or ``None``."""
    short = name.rpartition(".")[2]
    return next((kind for kind, pat in patterns if fnmatch.fnmatchcase(short, pat)), None)


def survived(code: int | None) -> bool:
    """Whether a mutant survived its tests (or no test reached it)."""
    return code == 0 or code in NO_TESTS


def combined(base: Path, work: Path) -> dict[str, dict[str, int | None]]:
    """The base staging's results, with those retested in ``work`` (its survivors) taken from there, under
    ``work``'s name."""
    first = results(base).get(base.name, {})
    again = results(work).get(work.name, {})
    return {work.name: {name: again[name] if survived(code) and again.get(name) is not None else code
                        for name, code in first.items()}}


def report(label: str, res: dict[str, dict[str, int | None]], modules: list[str], *, survivors: bool) -> None:
    """Print the per-module scores (or the surviving mutants' names)."""
    if not res:
        print(f"no mutmut results in {label} yet", file=sys.stderr)
        return
    if survivors:
        for module in modules:
            patterns = classified(module)
            for name, code in sorted(res.get(module, {}).items()):
                if survived(code):
                    print(name, "survived" if code == 0 else "no test reaches it",
                          *([] if patterns is None else [kind_of(name, patterns) or "UNLISTED"]))
        return
    print(f"{label}: score = killed (timeouts included) / tested")
    print(f"{'module':<14} {'mutants':>7} {'killed':>6} {'timeout':>7} {'survived':>8} {'no test':>7} "
          f"{'untested':>8} {'score':>6}")
    for module in modules:
        if module not in res:
            continue
        n: Counter[str] = Counter()
        for code in res[module].values():
            n["killed" if code in KILLED else "timeout" if code in TIMEOUT else "survived" if code == 0
              else "no test" if code in NO_TESTS else "untested" if code is None else "other"] += 1
        tested = n["killed"] + n["timeout"] + n["survived"] + n["no test"]
        score = f"{100.0 * (n['killed'] + n['timeout']) / tested:5.1f}%" if tested else "     -"
        print(f"{module:<14} {len(res[module]):>7} {n['killed']:>6} {n['timeout']:>7} {n['survived']:>8} "
              f"{n['no test']:>7} {n['untested']:>8} {score:>6}")
        patterns = classified(module)
        if patterns is not None:
            kinds = Counter(kind_of(name, patterns) or "unlisted"
                            for name, code in res[module].items() if survived(code))
            rest = tested - kinds["equivalent"] - kinds["unreachable"]
            exact = "" if kinds["unlisted"] == 0 else f" (a lower bound: {kinds['unlisted']} survivors not in the list)"
            print(f"{'':<14} survivors: " + ", ".join(f"{kinds[k]} {k}" for k in (*KINDS, "unlisted")) +
                  (f"; non-equivalent {100.0 * (n['killed'] + n['timeout']) / rest:5.1f}% "
                   f"({n['killed'] + n['timeout']} / {rest}){exact}" if rest else ""))


def run(work: Path, *, jobs: int, retest: bool, only: Path | None, lines: bool) -> None:
    """Run mutmut on the not yet tested mutants of the staging ``work``'s module (and, with ``retest``,
    its survivors); with ``only``, on the survivors of that staging directory's run instead.  With
    ``lines``, each mutant runs only the tests that execute the statement it changes."""
    module = work.name
    if work.parent.name == ".mutation" and restore_results(work):
        print(f"[mutation] {module}: started from the kept results ({STORE.name}/{module}.json)", file=sys.stderr)
    res = results(work).get(module, {})
    digest = _digest(work)
    env = dict(os.environ, LPV_MODEL_SERVER_JIT="0",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT / "scripts"), os.environ.get("PYTHONPATH")])))
    env.update(SECOND[module][2] if module in SECOND else {})
    stale = _refresh_stats(work, digest)
    if stale:
        print(f"[mutation] {module}: module or tests changed, mutmut's test map is collected again", file=sys.stderr)
    if lines:
        line_map, fresh = _line_map(work, digest, env)
        stale = stale or fresh
        env.update(LPV_MUTATION_LINES=str(line_map),
                   PYTEST_ADDOPTS=" ".join(filter(None, [os.environ.get("PYTEST_ADDOPTS"), "-p mutation_lines"])))
    # Tried again: mutants without a test of their function (33, decided without running anything)
    # always; every survivor when the module, the tests or the maps changed (its verdict was reached
    # with other tests); those without a test of their line (pytest's 5) when every test is to run.
    retry = {name for name, code in res.items()
             if code == 33 or (survived(code) and stale) or (code == 5 and not lines)}
    if only is not None:
        names = [name for name, code in results(only).get(only.name, {}).items()
                 if survived(code) and (retest or res.get(name) is None or name in retry)]
        if not names:
            print(f"[mutation] {module}: no survivors of {only.parent.name} left to test", file=sys.stderr)
            return
    elif res:
        names = [name for name, code in res.items()
                 if code is None or name in retry or (retest and survived(code))]
        if not names:
            print(f"[mutation] {module}: nothing left to test", file=sys.stderr)
            return
    else:  # first run: mutmut generates the mutants and tests them all
        names = []
    start = time.monotonic()
    # nice: the cores are shared; each of mutmut's children runs the tests covering one mutant.
    code = subprocess.run(["nice", "-n", "10", str(ROOT / ".venv/bin/mutmut"), "run", "--max-children", str(jobs),
                           *names], cwd=work, env=env).returncode
    print(f"[mutation] {module}: mutmut exit code {code}, {len(names) or 'all'} mutants, "
          f"wall time {time.monotonic() - start:.0f} s", file=sys.stderr)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("modules", nargs="*", choices=[[], *MODULES, *SECOND], metavar="MODULE",
                    help="core modules (or second selections) to test, one after the other "
                         f"(default: all of {', '.join([*MODULES, *SECOND])})")
    ap.add_argument("--base", metavar="REV", help="use the tests of this git revision instead of the working tree's")
    ap.add_argument("--jobs", type=int, default=2, help="mutmut's parallel children (default 2)")
    ap.add_argument("--retest-survivors", action="store_true", help="test the surviving mutants again")
    ap.add_argument("--survivors-of", metavar="REV",
                    help="test (with the working tree's tests) only the survivors of the run with --base REV")
    ap.add_argument("--all-tests", action="store_true",
                    help="run every test that calls a mutant's function, not only those that execute its line")
    ap.add_argument("--report", action="store_true", help="only print the scores")
    ap.add_argument("--survivors", action="store_true", help="with --report: list the surviving mutants")
    args = ap.parse_args(argv)
    modules = list(args.modules) or [*MODULES, *SECOND]
    res: dict[str, dict[str, int | None]] = {}
    before: dict[str, dict[str, int | None]] = {}
    for module in modules:
        work = staging(args.base, module)
        if module in SECOND:  # the survivors of the module's own selection (same base)
            only: Path | None = staging(args.base, module_of(module))
        else:
            only = staging(args.survivors_of, module) if args.survivors_of else None
        if not args.report:
            run(work, jobs=args.jobs, retest=args.retest_survivors, only=only, lines=not args.all_tests)
        if args.base is None:
            save_results(work)
        if only is None:
            res.update(results(work))
        else:
            before.update(results(only))
            res.update(combined(only, work))
    label = ".mutation" if args.base is None else f".mutation-{args.base}"
    if args.survivors_of is None:
        report(label, res, modules, survivors=args.survivors)
        return 0
    report(f"the suite of {args.survivors_of}", before, modules, survivors=False)
    print("\nwith the working tree's tests (the survivors above retested):")
    report(label, res, modules, survivors=args.survivors)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
