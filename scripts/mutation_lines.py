"""pytest plugin of scripts/mutation.py: each mutant is run with only the tests that execute its line.

mutmut runs, for a mutant, every test of the selection that calls the mutated *function*.  A test that
calls the function but never executes the mutated statement cannot tell the mutant from the code: the
mutated copy runs exactly like the original until that statement.  Two modes, chosen by environment
variables (``scripts/mutation.py`` sets them):

``LPV_MUTATION_RECORD=<file.json>``, ``LPV_MUTATION_MODULE=<module>``
    Record, with coverage.py's dynamic contexts, which tests execute which lines of
    ``lpv_model_server/<module>.py`` (one clean run of the selection), and write the map: for every
    function of the module and every line offset from its ``def``, the tests that execute the
    innermost statement holding that line (the header of a compound statement: its lines before the
    body).  Lines executed while a fixture is set up or torn down, or while tests are collected, map to
    every test (a module-scoped fixture's work is shared by the tests that use it), and so do the
    lines of a signature (defaults are evaluated once, when the function is defined).
``LPV_MUTATION_LINES=<file.json>``
    In a mutmut child (``MUTANT_UNDER_TEST`` names a mutant), deselect the tests that do not execute
    the statements the mutant changes (the difference of its source and mutmut's copy of the
    original).  When the copy does not match the recorded function, or anything is unexpected, every
    test is kept.  With no test left, pytest exits with code 5, which mutmut reports as "no tests".
"""

from __future__ import annotations

import ast
import difflib
import hashlib
import inspect
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

#: The phase recorded as a context's suffix; "call" is the test's own code.
_CALL = "call"


def _function_nodes(tree: ast.Module) -> Iterator[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
    """``(qualified name, node)`` of the module's functions and of its classes' methods (what mutmut
    mutates)."""
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node.name, node
        elif isinstance(node, ast.ClassDef):
            for sub in node.body:
                if isinstance(sub, ast.FunctionDef | ast.AsyncFunctionDef):
                    yield f"{node.name}.{sub.name}", sub


def _body_key(lines: list[str], name: str) -> str:
    """A digest of a function's text from its ``def`` line, with its name blanked (mutmut renames its
    copies)."""
    first = lines[0].replace(f"def {name}(", "def (", 1)
    return hashlib.sha256("\n".join([first, *lines[1:]]).encode()).hexdigest()


def _children(stmt: ast.AST) -> list[ast.AST]:
    """The statements (and exception handlers, match cases) directly nested in ``stmt``."""
    out: list[ast.AST] = []
    for field in ("body", "orelse", "finalbody", "handlers", "cases"):
        value = getattr(stmt, field, None)
        if isinstance(value, list):
            out.extend(v for v in value if hasattr(v, "lineno") or isinstance(v, ast.match_case))
    return out


def _first_line(node: ast.AST) -> int:
    if isinstance(node, ast.match_case):
        return int(node.pattern.lineno)
    assert isinstance(node, ast.stmt | ast.excepthandler)
    return node.lineno


def _last_line(node: ast.AST) -> int:
    if isinstance(node, ast.match_case):
        return max(_last_line(s) for s in node.body)
    assert isinstance(node, ast.stmt | ast.excepthandler)
    return int(node.end_lineno or node.lineno)


def _span(stmts: list[ast.AST], line: int) -> tuple[int, int] | None:
    """The lines ``(first, last)`` of the innermost statement among ``stmts`` (recursively) that holds
    ``line`` (for a compound statement whose header holds it: the header), or ``None``."""
    for stmt in stmts:
        if not _first_line(stmt) <= line <= _last_line(stmt):
            continue
        inner = _children(stmt)
        if not inner:
            return _first_line(stmt), _last_line(stmt)
        head_end = min(_first_line(s) for s in inner) - 1
        if line <= head_end:
            return _first_line(stmt), head_end
        found = _span(inner, line)
        # A line between nested blocks ("else:", "finally:") holds no code of its own.
        return found if found is not None else (_first_line(stmt), _last_line(stmt))
    return None


def _line_map(source: str, contexts: dict[int, set[str]], tests: list[str]) -> dict[str, Any]:
    """The recorded map of one module (see the module docstring) from coverage's
    ``{line: {context}}``."""
    index = {t: i for i, t in enumerate(tests)}
    shared = {line for line, ctx in contexts.items() if any(not c.endswith(f"|{_CALL}") for c in ctx)}
    calls = {line: {index[c.rsplit("|", 1)[0]] for c in ctx if c.endswith(f"|{_CALL}")
                    and c.rsplit("|", 1)[0] in index} for line, ctx in contexts.items()}
    lines = source.splitlines()
    functions: dict[str, Any] = {}
    for qualname, node in _function_nodes(ast.parse(source)):
        start, end = node.lineno, int(node.end_lineno or node.lineno)
        body_start = node.body[0].lineno
        by_offset: dict[str, list[int] | None] = {}
        for line in range(start, end + 1):
            span = None if line < body_start else _span(list(node.body), line)
            if span is None:
                by_offset[str(line - start)] = None
                continue
            covered = range(span[0], span[1] + 1)
            if any(ln in shared for ln in covered):
                by_offset[str(line - start)] = None
            else:
                by_offset[str(line - start)] = sorted(set().union(*(calls.get(ln, set()) for ln in covered)))
        functions[qualname] = {"key": _body_key(lines[start - 1:end], node.name), "offsets": by_offset}
    return {"tests": tests, "functions": functions}


class _Recorder:
    """Record mode: coverage contexts per test phase, then the map."""

    def __init__(self, out: Path, module: str) -> None:
        import coverage

        self.out = out
        self.module = module
        self.tests: list[str] = []
        self.cov = coverage.Coverage(data_file=None, include=[f"*/lpv_model_server/{module}.py"])
        self.cov.start()
        self.cov.switch_context("collect|collect")

    def _phase(self, item: pytest.Item, phase: str) -> None:
        self.cov.switch_context(f"{item.nodeid}|{phase}")

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_setup(self, item: pytest.Item) -> Iterator[None]:
        self.tests.append(item.nodeid)
        self._phase(item, "setup")
        yield

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_call(self, item: pytest.Item) -> Iterator[None]:
        self._phase(item, _CALL)
        yield

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_teardown(self, item: pytest.Item) -> Iterator[None]:
        self._phase(item, "teardown")
        yield
        self.cov.switch_context("between|between")

    def pytest_unconfigure(self, config: pytest.Config) -> None:
        self.cov.stop()
        data = self.cov.get_data()
        files = [f for f in data.measured_files() if f.endswith(f"lpv_model_server/{self.module}.py")]
        if len(files) != 1:
            raise RuntimeError(f"mutation_lines: measured {files} for module {self.module}")
        contexts = {line: set(ctx) for line, ctx in data.contexts_by_lineno(files[0]).items()}
        mapping = _line_map(Path(files[0]).read_text(), contexts, self.tests)
        tmp = self.out.with_suffix(".tmp")
        tmp.write_text(json.dumps(mapping))
        tmp.replace(self.out)


def _source_lines(func: Any) -> list[str]:
    lines = inspect.getsource(func).splitlines()
    while lines and lines[0].lstrip().startswith("@"):
        lines.pop(0)
    return lines


def _tests_of_mutant(mapping: dict[str, Any], mutant: str) -> set[str] | None:
    """The tests that execute the statements ``mutant`` changes, or ``None`` (keep every test)."""
    module_name, _, name = mutant.rpartition(".")
    base, _, number = name.rpartition("__mutmut_")
    module = sys.modules.get(module_name)
    if module is None or not number.isdigit():
        return None
    if base.startswith("xǁ"):
        cls_name, method = base[2:].split("ǁ", 1)
        owner: Any = getattr(module, cls_name)
        qualname = f"{cls_name}.{method}"
    else:
        owner, method = module, base[2:]
        qualname = method
    record = mapping["functions"].get(qualname)
    if record is None:
        return None
    orig = _source_lines(getattr(owner, f"{base}__mutmut_orig"))
    mut = _source_lines(getattr(owner, name))
    if _body_key(orig, f"{base}__mutmut_orig") != record["key"]:
        return None
    mut[0] = mut[0].replace(f"def {name}(", f"def {base}__mutmut_orig(", 1)
    changed: set[int] = set()
    for tag, i1, i2, _, _ in difflib.SequenceMatcher(None, orig, mut, autojunk=False).get_opcodes():
        if tag != "equal":
            changed.update(range(i1, i2) if i2 > i1 else (max(i1 - 1, 0), i1))
    tests: set[str] = set()
    for offset in changed:
        ids = record["offsets"].get(str(offset))
        if ids is None:
            return None
        tests.update(mapping["tests"][i] for i in ids)
    return tests


#: The maps read, by path: read once in mutmut's main process, inherited by its forked children.
_MAPS: dict[str, dict[str, Any]] = {}


class _Selector:
    """Select mode: keep, in a mutant's run, the tests that execute its changed statements."""

    def __init__(self, path: str) -> None:
        if path not in _MAPS:
            _MAPS[path] = json.loads(Path(path).read_text())
        self.mapping = _MAPS[path]

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, config: pytest.Config, items: list[pytest.Item]) -> None:
        mutant = os.environ.get("MUTANT_UNDER_TEST", "")
        if "__mutmut_" not in mutant:  # mutmut's own runs: stats, clean tests, forced failure
            return
        try:
            keep = _tests_of_mutant(self.mapping, mutant)
        except (AttributeError, OSError, TypeError, ValueError, KeyError, IndexError):
            keep = None
        if keep is None:
            return
        deselected = [item for item in items if item.nodeid not in keep]
        if deselected:
            config.hook.pytest_deselected(items=deselected)
            items[:] = [item for item in items if item.nodeid in keep]


def pytest_configure(config: pytest.Config) -> None:
    record = os.environ.get("LPV_MUTATION_RECORD")
    lines = os.environ.get("LPV_MUTATION_LINES")
    if record:
        config.pluginmanager.register(_Recorder(Path(record), os.environ["LPV_MUTATION_MODULE"]),
                                      "lpv_mutation_recorder")
    elif lines and not config.pluginmanager.has_plugin("lpv_mutation_selector"):
        config.pluginmanager.register(_Selector(lines), "lpv_mutation_selector")
