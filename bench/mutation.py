"""Mutation testing of the certificate, the control law and the tank accounting, numba-aware.

    python bench/mutation.py --files lagav_env/certificate.py --max-mutants 5     # smoke, ~1-2 min
    python bench/mutation.py --list                                 # the mutants of the default targets
    python bench/mutation.py --results out/mutation.csv             # all of them (resumable)
    python bench/mutation.py --results out/mutation.csv --retest survived --tests tests/unit
    python bench/mutation.py --files lagav_env/control/law.py --max-mutants 30 \
        --late tests/unit/test_setpoint_boundaries.py                # score with and without that file

Cost (2 shared cores): the baseline compiles every kernel once per copy (~1.5 min); a mutant of a
pure-Python file (design.py) then takes ~5 s, one of compiled code ~5-15 s when a direct test kills
it and ~40-70 s when only a closed-loop test (which compiles the whole kernel again) does.

One deliberate bug at a time is written into a COPY of the repository (the tracked and untracked,
not ignored, files of the working tree, copied once into a temporary directory: the shared working
tree is never written), and a test selection is run against it in a fresh process with a timeout.
A mutant is *killed* when a test fails (or the run errors or times out) and *survives* when the
selection passes.

Targets (``--files``): ``path`` (the whole file), ``path::f,g`` (the top-level functions or classes
``f`` and ``g``), ``path::f[TEXT]`` (the ``if`` statements inside ``f`` whose condition contains
TEXT) and ``path:A-B`` (lines A to B). Docstrings, comments, annotations, decorators, f-strings and
``raise`` statements (error messages) are never mutated. Operators:

* ``cmp``: ``<`` and ``<=``, ``>`` and ``>=``, ``==`` and ``!=``, ``is`` and ``is not``, ``in`` and
  ``not in`` swapped;
* ``and->or`` / ``or->and`` (all the operators of one chain), ``drop-operand`` (one operand of an
  ``and``/``or`` chain deleted: a premise removed);
* ``+->-`` / ``-->+`` (binary and augmented), ``drop-term`` (one term of a sum removed; an augmented
  ``x += t`` becomes ``x += 0``), ``neg`` (a unary minus removed), ``not`` (a ``not`` removed);
* ``const``: ``0 -> 1``, ``1 -> 0``, ``n -> n - 1``; floats ``0.0 -> 1.0``, ``1.0 -> 0.0``, a tolerance
  ``<= 1e-6 -> 0.0``, ``x in (0, 1) -> 1.0``, ``x -> x + 1`` otherwise; ``True`` and ``False``
  swapped;
* ``return-not``: a returned boolean (a comparison, ``and``/``or``, ``not``, ``bool(...)``, or any
  return of a function annotated ``-> bool``) negated;
* ``drop-item``: one entry of a dict literal deleted (a premise removed from the list);
* ``min<->max``, and ``drop-arg`` (one argument of a ``min``/``max`` of three or more).

**numba.** Compiled functions are cached by source file, and numba does not notice that a function
it cached calls into a file that changed, so a stale cache would hide a mutation. Every mutant
therefore runs with ``NUMBA_CACHE_DIR`` pointing to a fresh, empty directory, into which the
baseline's cache entries are copied only for the modules that neither are the mutated module nor
import it, directly or not (the import graph is read from the copy's sources): what numba finds
there cannot depend on the mutation. ``--no-seed-cache`` leaves the directory empty (every mutant
then compiles everything it calls: ~50 s for the simulation kernel). ``PYTHONDONTWRITEBYTECODE``
keeps a same-size mutant written within one second of another from reusing a stale ``.pyc``.

**Why not mutmut.** mutmut 3 compiles every mutant of a function into the file and switches
between them with a Python trampoline that reads an environment variable: a ``@njit`` function
cannot call it in nopython mode, so the compiled code (the kernel, the set-point rule, the law)
could not be mutated at all; mutmut 2 writes its mutants into the working tree itself and knows
nothing of numba's cache. Neither copies the tree or isolates the cache per mutant.

Each finished mutant is appended to the ``--results`` CSV at once, so an interrupted run resumes
where it stopped (a mutant is identified by file, position, operator, change and a hash of the
file's original text: edit the file and its rows no longer match). ``--jobs J`` runs J mutants at a
time in J copies (default 1; the baseline is then run J times to warm each copy's cache).
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import csv
import hashlib
import io
import itertools
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tokenize
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

DEFAULT_TARGETS = [
    "lagav_env/certificate.py",
    "lagav_env/robust.py",
    "lagav_env/control/faults.py",
    "lagav_env/control/cbf.py",
    "lagav_env/control/setpoint.py",
    "lagav_env/control/law.py",
    "lagav_env/control/avoidance.py",
    "lagav_env/control/objective.py",
    "lagav_env/control/packing.py",
    "lagav_env/sim.py::tank_scale,_swarm_energy,tank_energy,advance[MODE_TANK]",
]

#: The tests run against a mutant of each file, most discriminating and cheapest first (``-x``
#: stops at the first failure, so a killed mutant costs little; the closed-loop runs, which compile
#: the whole kernel, come last). Missing files are left out.
_BANK_DIRECT = [
    "tests/unit/test_bank.py::test_a_zero_capacity_bank_credited_with_eq6s_budget_is_eq6",
    "tests/unit/test_bank.py::test_bank_step_pays_the_exact_rise_and_never_overdraws",
    "tests/unit/test_bank.py::test_lead_target_turns_right_when_pushed_back_and_not_otherwise",
    "tests/unit/test_bank.py::test_lead_target_passes_on_the_side_the_neighbours_push_to",
]
_BANK_CERTIFY = [
    "tests/unit/test_bank.py::test_banks_start_at_alpha_minus_Vo_and_certify_W0",
    "tests/unit/test_bank.py::test_certify_adds_the_reserve_to_both_forms_and_refuses_a_bad_one",
]
_BANK_CLOSED_LOOP = [
    "tests/unit/test_bank.py::test_eq6_as_printed_is_unchanged_step_for_step",
    "tests/unit/test_bank.py::test_a_lone_agent_arrives_and_W_stays_constant",
    "tests/unit/test_bank.py::test_the_certified_reproduction_is_certified_and_keeps_its_margin",
]
_TANK_CERTIFY = [
    "tests/unit/test_tank.py::test_sized_tanks_leave_the_margin_and_certify",
    "tests/unit/test_tank.py::test_tank_certificate_names_what_fails",
]
TEST_SELECTION = {
    "lagav_env/certificate.py": [
        "tests/unit/test_mutants_design.py",
        "tests/unit/test_certificate_verdict.py",
        "tests/unit/test_design.py",
        *_TANK_CERTIFY,
        *_BANK_CERTIFY,
        "tests/unit/test_bank.py::test_the_certified_reproduction_is_certified_and_keeps_its_margin",
    ],
    "lagav_env/control/setpoint.py": [
        "tests/unit/test_setpoint_boundaries.py",
        "tests/unit/test_mutants_setpoint.py",
        "tests/unit/test_setpoint.py",
        *_BANK_DIRECT,
        *_BANK_CERTIFY,
        *_BANK_CLOSED_LOOP,
    ],
    "lagav_env/control/law.py": [
        "tests/unit/test_setpoint_boundaries.py",
        "tests/unit/test_objective_avoidance.py",
        "tests/unit/test_neighbors.py",
        "tests/unit/test_mutants_law_packing.py",
        "tests/unit/test_certificate_verdict.py",
        "tests/unit/test_design.py",
        *_BANK_CLOSED_LOOP,
    ],
    "lagav_env/control/avoidance.py": [
        "tests/unit/test_objective_avoidance.py",
        "tests/unit/test_mutants_avoidance_objective.py",
        "tests/unit/test_certificate_verdict.py",
        "tests/unit/test_design.py",
        *_BANK_CLOSED_LOOP,
    ],
    "lagav_env/control/objective.py": [
        "tests/unit/test_objective_avoidance.py",
        "tests/unit/test_mutants_avoidance_objective.py",
        "tests/unit/test_setpoint.py",
        "tests/unit/test_design.py",
        *_BANK_DIRECT,
        *_BANK_CLOSED_LOOP,
    ],
    "lagav_env/robust.py": ["tests/unit/test_mutants_robust.py", "tests/unit/test_faults.py"],
    "lagav_env/control/faults.py": ["tests/unit/test_mutants_faults.py", "tests/unit/test_faults.py"],
    "lagav_env/control/cbf.py": [
        "tests/unit/test_cbf.py",
        "tests/unit/test_faults.py::test_cbf_reads_through_the_faults",
        "tests/behaviour/test_cbf_shield.py",
    ],
    "lagav_env/control/packing.py": [
        "tests/unit/test_packing.py",
        "tests/unit/test_mutants_law_packing.py",
        "tests/unit/test_params.py",
        "tests/unit/test_design.py",
    ],
    "lagav_env/sim.py": [
        "tests/unit/test_tank_scale_corners.py",
        "tests/unit/test_mutants_tank.py",
        "tests/unit/test_tank.py::test_tank_scale_is_the_largest_affordable_scale",
        *(
            f"tests/unit/test_tank.py::test_{name}"
            for name in (
                "tank_plus_kinetic_energy_changes_by_the_unrefunded_dissipation",
                "an_empty_tank_scales_the_force_back_and_never_goes_negative",
                "braking_refills_the_tank_up_to_its_cap",
                "the_objective_force_is_projected_into_mubar_beta",
                "terrain_vehicle_accounting_is_first_order",
            )
        ),
        *_TANK_CERTIFY,
    ],
}
FALLBACK_TESTS = ["tests/unit"]

CSV_FIELDS = ["key", "file", "line", "operator", "original", "replacement", "status", "seconds", "detail"]
KILLED = ("killed", "timeout", "error")


# ---------------------------------------------------------------------------- mutants


@dataclass(frozen=True)
class Mutant:
    path: str  # relative to the repository
    line: int
    col: int
    operator: str
    original: str  # for display
    replacement: str
    edits: tuple[tuple[int, int, str], ...]  # (start, end, new text), character offsets
    digest: str  # of the file's original text

    @property
    def key(self) -> str:
        spans = ";".join(f"{a}-{b}={t}" for a, b, t in self.edits)
        raw = f"{self.path}|{self.digest}|{self.operator}|{spans}"
        return hashlib.sha1(raw.encode()).hexdigest()[:16]

    def apply(self, text: str) -> str:
        for start, end, new in sorted(self.edits, reverse=True):
            text = text[:start] + new + text[end:]
        return text

    def describe(self) -> str:
        return (
            f"{self.path}:{self.line}:{self.col}: {self.operator}: {self.original!r} -> {self.replacement!r}"
        )


@dataclass
class Target:
    path: str
    functions: list[str] = field(default_factory=list)  # "f" or "f[TEXT]"
    lines: tuple[int, int] | None = None

    @classmethod
    def parse(cls, spec: str) -> Target:
        if "::" in spec:
            path, names = spec.split("::", 1)
            return cls(path, functions=_split_names(names))
        match = re.fullmatch(r"(.+?):(\d+)-(\d+)", spec)
        if match:
            return cls(match[1], lines=(int(match[2]), int(match[3])))
        return cls(spec)


def _split_names(names: str) -> list[str]:
    """``f,g[a, b],h`` -> ``["f", "g[a, b]", "h"]`` (commas inside brackets kept)."""
    out, depth, cur = [], 0, ""
    for ch in names:
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
            continue
        depth += (ch == "[") - (ch == "]")
        cur += ch
    if cur.strip():
        out.append(cur.strip())
    return out


class _Source:
    """Offsets in one file's text: ast positions (UTF-8 byte columns) and tokens (character columns)."""

    def __init__(self, text: str):
        self.text = text
        self.lines = text.splitlines(keepends=True)
        self.starts = [0]
        for line in self.lines:
            self.starts.append(self.starts[-1] + len(line))
        layout = (tokenize.NEWLINE, tokenize.NL, tokenize.COMMENT, tokenize.INDENT, tokenize.DEDENT)
        self.all_tokens = [
            (tok, self.starts[tok.start[0] - 1] + tok.start[1], self.starts[tok.end[0] - 1] + tok.end[1])
            for tok in tokenize.generate_tokens(io.StringIO(text).readline)
            if tok.type not in layout
        ]
        self.tokens = [t for t in self.all_tokens if t[0].type in (tokenize.OP, tokenize.NAME)]

    def offset(self, lineno: int, col_bytes: int) -> int:
        line = self.lines[lineno - 1]
        return self.starts[lineno - 1] + len(line.encode()[:col_bytes].decode(errors="ignore"))

    def span(self, node: ast.AST) -> tuple[int, int]:
        return self.offset(node.lineno, node.col_offset), self.offset(node.end_lineno, node.end_col_offset)

    def seg(self, a: int, b: int) -> str:
        return self.text[a:b]

    def find(self, a: int, b: int, strings: tuple[str, ...]) -> tuple[int, int] | None:
        """The first token in [a, b) whose text is one of ``strings``: (start, end)."""
        for tok, s, e in self.tokens:
            if s >= b:
                break
            if s >= a and tok.string in strings:
                return s, e
        return None

    def next_token_start(self, pos: int) -> int:
        for _, s, _ in self.all_tokens:
            if s >= pos:
                return s
        return len(self.text)

    def line_col(self, pos: int) -> tuple[int, int]:
        lo, hi = 0, len(self.starts) - 1
        while lo < hi - 1:
            mid = (lo + hi) // 2
            if self.starts[mid] <= pos:
                lo = mid
            else:
                hi = mid
        return lo + 1, pos - self.starts[lo]


CMP_SWAP = {
    ast.Lt: ("<", "<="),
    ast.LtE: ("<=", "<"),
    ast.Gt: (">", ">="),
    ast.GtE: (">=", ">"),
    ast.Eq: ("==", "!="),
    ast.NotEq: ("!=", "=="),
    ast.Is: ("is", "is not"),
    ast.IsNot: ("is not", "is"),
    ast.In: ("in", "not in"),
    ast.NotIn: ("not in", "in"),
}


def _const_replacement(value) -> str | None:
    if isinstance(value, bool):
        return repr(not value)
    if isinstance(value, int):
        return "1" if value == 0 else "0" if value == 1 else repr(value - 1)
    if isinstance(value, float):
        if value == 0.0:
            return "1.0"
        if value == 1.0:
            return "0.0"
        if abs(value) <= 1e-6:
            return "0.0"
        if 0.0 < value < 1.0:
            return "1.0"
        return repr(value + 1.0)
    return None


def _skipped_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes never mutated: docstrings, annotations, decorators, f-strings, raises."""
    skip: set[int] = set()

    def mark(node):
        for sub in ast.walk(node):
            skip.add(id(sub))

    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                mark(body[0])
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for deco in node.decorator_list:
                mark(deco)
            if node.returns is not None:
                mark(node.returns)
            for arg in [*node.args.args, *node.args.kwonlyargs, *node.args.posonlyargs]:
                if arg.annotation is not None:
                    mark(arg.annotation)
        if isinstance(node, ast.ClassDef):
            for deco in node.decorator_list:
                mark(deco)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, (ast.JoinedStr, ast.Raise, ast.Import, ast.ImportFrom)):
            mark(node)
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            mark(node)  # bare strings (comments in disguise)
    return skip


def _regions(tree: ast.Module, src: _Source, target: Target) -> list[tuple[int, int]]:
    if target.lines:
        a, b = target.lines
        return [(src.starts[a - 1], src.starts[min(b, len(src.lines))])]
    if not target.functions:
        return [(0, len(src.text))]
    regions = []
    defs = {n.name: n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    for spec in target.functions:
        name, _, text = spec.partition("[")
        text = text[:-1] if text.endswith("]") else text
        if name not in defs:
            raise SystemExit(f"{target.path}: no top-level function or class {name!r}")
        node = defs[name]
        if not text:
            regions.append(src.span(node))
            continue
        found = [n for n in ast.walk(node) if isinstance(n, ast.If) and text in ast.unparse(n.test)]
        if not found:
            raise SystemExit(f"{target.path}: no 'if' with {text!r} in its condition inside {name}")
        # the body of each matching ``if`` (its ``else`` belongs to the other modes)
        regions += [(src.span(n.body[0])[0], src.span(n.body[-1])[1]) for n in found]
    return regions


def _return_is_bool(node: ast.Return, func: ast.AST | None) -> bool:
    value = node.value
    if value is None:
        return False
    if isinstance(value, (ast.Compare, ast.BoolOp)) or (
        isinstance(value, ast.UnaryOp) and isinstance(value.op, ast.Not)
    ):
        return True
    if isinstance(value, ast.Constant) and isinstance(value.value, bool):
        return True
    if isinstance(value, ast.Call) and isinstance(value.func, ast.Name) and value.func.id == "bool":
        return True
    returns = getattr(func, "returns", None)
    return (isinstance(returns, ast.Name) and returns.id == "bool") or (
        isinstance(returns, ast.Constant) and returns.value == "bool"
    )


def mutants_for(target: Target, root: Path) -> list[Mutant]:
    text = (root / target.path).read_text()
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    tree = ast.parse(text)
    src = _Source(text)
    skip = _skipped_nodes(tree)
    regions = _regions(tree, src, target)
    out: list[Mutant] = []

    def inside(pos: int) -> bool:
        return any(a <= pos < b for a, b in regions)

    def add(operator, edits, original, replacement):
        edits = tuple(edits)
        pos = min(e[0] for e in edits)
        if not inside(pos):
            return
        line, col = src.line_col(pos)
        out.append(Mutant(target.path, line, col, operator, original, replacement, edits, digest))

    parents: dict[int, ast.AST] = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            parents[id(child)] = node

    def enclosing_function(node):
        while id(node) in parents:
            node = parents[id(node)]
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                return node
        return None

    for node in ast.walk(tree):
        if id(node) in skip or not hasattr(node, "lineno"):
            continue
        if isinstance(node, ast.Compare):
            left = node.left
            for op, right in zip(node.ops, node.comparators, strict=True):
                old, new = CMP_SWAP[type(op)]
                a, b = src.span(left)[1], src.span(right)[0]
                first = src.find(a, b, (old.split()[0],))
                if first is not None:
                    if " " in old:  # two tokens: "is not", "not in"
                        second = src.find(first[1], b, (old.split()[1],))
                        start, end = first[0], second[1]
                    else:
                        start, end = first
                    add("cmp", [(start, end, new)], old, new)
                left = right
        elif isinstance(node, ast.BoolOp):
            word = "and" if isinstance(node.op, ast.And) else "or"
            other = "or" if word == "and" else "and"
            spans = [src.span(v) for v in node.values]
            edits = []
            for (_, prev_end), (next_start, _) in itertools.pairwise(spans):
                tok = src.find(prev_end, next_start, (word,))
                if tok is not None:
                    edits.append((tok[0], tok[1], other))
            if len(edits) == len(spans) - 1:
                add(f"{word}->{other}", edits, word, other)
            if len(edits) == len(spans) - 1:  # delete from one operator to the next (parentheses too)
                node_start, node_end = src.span(node)
                for k, v in enumerate(node.values):
                    if k == 0:
                        cut = (node_start, src.next_token_start(edits[0][1]))
                    elif k == len(spans) - 1:
                        cut = (_strip_left(src, edits[k - 1][0]), node_end)
                    else:
                        cut = (_strip_left(src, edits[k - 1][0]), _strip_left(src, edits[k][0]))
                    add("drop-operand", [(cut[0], cut[1], "")], ast.unparse(v), "")
        elif isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)) and not _texty(node):
            old, new = ("+", "-") if isinstance(node.op, ast.Add) else ("-", "+")
            a, b = src.span(node.left)[1], src.span(node.right)[0]
            tok = src.find(a, b, (old,))
            if tok is None:
                continue
            add(f"{old}->{new}", [(tok[0], tok[1], new)], old, new)
            node_start, node_end = src.span(node)
            add(
                "drop-term",
                [(_strip_left(src, tok[0]), node_end, "")],
                f"{old} {ast.unparse(node.right)}",
                "",
            )
            if not (isinstance(node.left, ast.BinOp) and isinstance(node.left.op, (ast.Add, ast.Sub))):
                add(
                    "drop-term",
                    [(node_start, src.next_token_start(tok[1]), "")],
                    f"{ast.unparse(node.left)} {old}",
                    "",
                )
        elif isinstance(node, ast.AugAssign) and isinstance(node.op, (ast.Add, ast.Sub)) and not _texty(node):
            old, new = ("+=", "-=") if isinstance(node.op, ast.Add) else ("-=", "+=")
            a, b = src.span(node.target)[1], src.span(node.value)[0]
            tok = src.find(a, b, (old,))
            if tok is None:
                continue
            add(f"{old}->{new}", [(tok[0], tok[1], new)], old, new)
            va, vb = src.span(node.value)
            add("drop-term", [(va, vb, "0")], ast.unparse(node.value), "0")
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not)):
            start = src.span(node)[0]
            operand = src.span(node.operand)[0]
            # the operand may sit in parentheses: keep them, drop only the operator (and its space)
            op_end = src.find(start, operand + 1, ("-", "not"))[1]
            name = "neg" if isinstance(node.op, ast.USub) else "not"
            add(name, [(start, src.next_token_start(op_end), "")], src.seg(start, op_end), "")
        elif isinstance(node, ast.Constant) and not isinstance(node.value, str):
            new = _const_replacement(node.value)
            if new is not None:
                a, b = src.span(node)
                add("const", [(a, b, new)], src.seg(a, b), new)
        elif isinstance(node, ast.Return) and _return_is_bool(node, enclosing_function(node)):
            a, b = src.span(node.value)
            add("return-not", [(a, a, "not ("), (b, b, ")")], src.seg(a, b)[:60], "not (...)")
        elif isinstance(node, ast.Dict) and len(node.keys) >= 2 and None not in node.keys:
            keys, values = node.keys, node.values
            for k in range(len(keys)):
                if k < len(keys) - 1:
                    cut = (src.span(keys[k])[0], src.span(keys[k + 1])[0])
                else:
                    cut = (src.span(values[k - 1])[1], src.span(values[k])[1])
                add("drop-item", [(cut[0], cut[1], "")], ast.unparse(keys[k]), "")
        elif (
            isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("min", "max")
        ):
            a, b = src.span(node.func)
            other = "max" if node.func.id == "min" else "min"
            add("min<->max", [(a, b, other)], node.func.id, other)
            args = node.args
            if len(args) >= 3 and not node.keywords:
                spans = [src.span(x) for x in args]
                for k in range(len(args)):
                    cut = (
                        (spans[k][0], spans[k + 1][0])
                        if k < len(args) - 1
                        else (spans[k - 1][1], spans[k][1])
                    )
                    add("drop-arg", [(cut[0], cut[1], "")], ast.unparse(args[k]), "")
    out.sort(key=lambda m: (m.line, m.col, m.operator, m.replacement))
    return out


def _texty(node: ast.AST) -> bool:
    """A concatenation of strings or lists (a report's text), not arithmetic."""
    operands = [node.left, node.right] if isinstance(node, ast.BinOp) else [node.value]
    kinds = (ast.JoinedStr, ast.List, ast.ListComp)
    return any(
        isinstance(x, kinds)
        or (isinstance(x, ast.Constant) and isinstance(x.value, str))
        or (isinstance(x, ast.BinOp) and _texty(x))
        for x in operands
    )


def _strip_left(src: _Source, pos: int) -> int:
    """Move ``pos`` left over spaces on its line (so that deleting ``" + t"`` leaves no gap)."""
    while pos > 0 and src.text[pos - 1] in " \t":
        pos -= 1
    return pos


# ---------------------------------------------------------------------------- the copy


def repository_files(repo: Path) -> list[str]:
    """The working tree's tracked files and its untracked, not ignored ones (read-only git)."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=repo,
        check=True,
        capture_output=True,
    ).stdout.decode()
    return [p for p in out.split("\0") if p and (repo / p).is_file()]


def make_copy(repo: Path, dest: Path, files: list[str]) -> None:
    for rel in files:
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(repo / rel, target)
    # setuptools maps these top-level folders into the package (pyproject package-dir); in the copy
    # a symlink lets the copy's lagav_env find them instead of the editable install's
    for folder, name in (("baselines", "baselines"), ("training", "training")):
        if (dest / folder).is_dir() and not (dest / "lagav_env" / name).exists():
            (dest / "lagav_env" / name).symlink_to(dest / folder, target_is_directory=True)


def module_of(rel: str) -> str | None:
    path = Path(rel)
    if path.suffix != ".py":
        return None
    parts = list(path.with_suffix("").parts)
    if parts[0] in ("baselines", "training"):
        parts = ["lagav_env", *parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(root: Path, files: list[str]) -> dict[str, set[str]]:
    """rel path -> the rel paths of the project modules it imports (any import statement)."""
    by_module = {module_of(rel): rel for rel in files if module_of(rel)}
    graph: dict[str, set[str]] = {}
    for rel in files:
        if not rel.endswith(".py"):
            continue
        try:
            tree = ast.parse((root / rel).read_text())
        except (SyntaxError, UnicodeDecodeError):
            continue
        deps = set()
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [f"{node.module}.{a.name}" for a in node.names]
            for name in names:  # the most specific project module named (a parent package's
                parts = name.split(".")  # __init__ runs too, but nothing of it is compiled in)
                for k in range(len(parts), 0, -1):
                    if ".".join(parts[:k]) in by_module:
                        deps.add(by_module[".".join(parts[:k])])
                        break
        deps.discard(rel)
        graph[rel] = deps
    return graph


def affected_by(graph: dict[str, set[str]], rel: str) -> set[str]:
    """``rel`` and every file that imports it, directly or not."""
    hit, todo = {rel}, [rel]
    while todo:
        cur = todo.pop()
        for other, deps in graph.items():
            if cur in deps and other not in hit:
                hit.add(other)
                todo.append(other)
    return hit


def cache_subdir(py_file: Path) -> str:
    """numba's sub-directory of ``NUMBA_CACHE_DIR`` for ``py_file`` (``_CacheLocator``)."""
    subpath = os.path.dirname(os.path.abspath(py_file))
    return "_".join([os.path.split(subpath)[-1], hashlib.sha1(subpath.encode()).hexdigest()])


def seed_cache(base: Path, fresh: Path, root: Path, files: list[str], exclude: set[str]) -> None:
    """Copy the baseline's numba cache entries of every file not in ``exclude`` into ``fresh``."""
    for rel in files:
        if not rel.endswith(".py") or rel in exclude:
            continue
        sub = cache_subdir(root / rel)
        stem = Path(rel).stem + "."
        src_dir = base / sub
        if not src_dir.is_dir():
            continue
        for entry in src_dir.iterdir():
            if entry.name.startswith(stem) and entry.suffix in (".nbi", ".nbc"):
                (fresh / sub).mkdir(parents=True, exist_ok=True)
                shutil.copy2(entry, fresh / sub / entry.name)


# ---------------------------------------------------------------------------- running


def run_tests(root: Path, tests: list[str], cache: Path, timeout: float) -> tuple[str, float, str]:
    env = dict(os.environ)
    env.update(
        PYTHONPATH=str(root),
        NUMBA_CACHE_DIR=str(cache),
        PYTHONDONTWRITEBYTECODE="1",
        PYTHONHASHSEED="0",
    )
    cmd = [
        sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--no-header",
        "--hypothesis-seed=0", "-W", "ignore::DeprecationWarning", *tests,
    ]  # fmt: skip
    shutil.rmtree(root / ".hypothesis", ignore_errors=True)  # no examples replayed from other mutants
    start = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True
    )
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, 9)
        proc.communicate()
        return "timeout", time.perf_counter() - start, f"> {timeout:.0f} s"
    seconds = time.perf_counter() - start
    text = out.decode(errors="replace")
    if proc.returncode == 0:
        return "survived", seconds, ""
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", text, re.M)
    detail = failed[0] if failed else text.strip().splitlines()[-1][:200] if text.strip() else ""
    detail = detail or f"exit code {proc.returncode}, no output"
    return ("killed" if proc.returncode == 1 else "error"), seconds, detail


def tests_for(rel: str, root: Path, override: list[str] | None, late: list[str] | None = None) -> list[str]:
    """The selection for a mutant of ``rel``; the files in ``late`` moved to its end (see ``--late``)."""
    chosen = [
        t for t in override or TEST_SELECTION.get(rel, FALLBACK_TESTS) if (root / t.split("::")[0]).exists()
    ]
    late = late or []
    return [t for t in chosen if not _is_late(t, late)] + [t for t in chosen if _is_late(t, late)]


def _is_late(test: str, late: list[str]) -> bool:
    return any(
        test == x or test.startswith(x.rstrip("/") + "::") or test.startswith(x.rstrip("/") + "/")
        for x in late
    )


class Worker:
    """One copy of the repository with its warm baseline cache; mutants run in it one at a time."""

    def __init__(self, index: int, work: Path, files: list[str], repo: Path):
        self.root = work / f"copy{index}"
        self.base_cache = work / f"cache{index}-baseline"
        self.cache = work / f"cache{index}-mutant"
        self.pristine = work / "pristine"
        self.files = files
        make_copy(repo, self.root, files)
        self.graph = import_graph(self.root, files)

    def baseline(self, tests: list[str], timeout: float) -> tuple[str, float, str]:
        return run_tests(self.root, tests, self.base_cache, timeout)

    def run(self, mutant: Mutant, tests: list[str], timeout: float, seed: bool) -> tuple[str, float, str]:
        path = self.root / mutant.path
        original = (self.pristine / mutant.path).read_text()
        path.write_text(mutant.apply(original))
        try:
            try:
                compile(path.read_text(), str(path), "exec")
            except SyntaxError as exc:
                return "error", 0.0, f"syntax: {exc.msg}"
            shutil.rmtree(self.cache, ignore_errors=True)
            self.cache.mkdir(parents=True)
            if seed:
                seed_cache(
                    self.base_cache, self.cache, self.root, self.files, affected_by(self.graph, mutant.path)
                )
            return run_tests(self.root, tests, self.cache, timeout)
        finally:
            shutil.copy2(self.pristine / mutant.path, path)  # the original bytes and mtime


def load_results(path: Path) -> dict[str, dict]:
    if not path.exists():
        return {}
    with path.open(newline="") as fh:
        return {row["key"]: row for row in csv.DictReader(fh)}


def write_results(path: Path, rows: dict[str, dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for row in rows.values():
            writer.writerow({k: row.get(k, "") for k in CSV_FIELDS})
    os.replace(tmp, path)


def summarize(
    mutants: list[Mutant], rows: dict[str, dict], src_root: Path, late: list[str] | None = None
) -> int:
    done = [(m, rows[m.key]) for m in mutants if m.key in rows]
    if late:  # the first failure in a late test: every earlier test passed, so the mutant survived those
        early = [
            r for _, r in done if r["status"] in KILLED and not _is_late(r["detail"].split(" ")[0], late)
        ]
        print(
            f"\nwithout the --late tests: {len(early)}/{len(done)} killed = "
            f"{100 * len(early) / max(len(done), 1):.1f} % (a timeout or error counts as killed early)"
        )
    killed = [m for m, r in done if r["status"] in KILLED]
    survived = [(m, r) for m, r in done if r["status"] == "survived"]
    by_status: dict[str, int] = {}
    for _, r in done:
        by_status[r["status"]] = by_status.get(r["status"], 0) + 1
    print()
    print(
        f"mutants run: {len(done)} of {len(mutants)} selected; "
        + ", ".join(f"{k} {v}" for k, v in by_status.items())
    )
    if done:
        print(f"score: {len(killed)}/{len(done)} killed = {100 * len(killed) / len(done):.1f} %")
    if survived:
        print("surviving mutants:")
        for m, _ in survived:
            line = (src_root / m.path).read_text().splitlines()[m.line - 1].strip()
            print(f"  {m.describe()}    | {line[:90]}")
    return len(survived)


def main(argv: list[str] | None = None) -> int:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--files", nargs="+", default=DEFAULT_TARGETS, help="targets (see above)")
    parser.add_argument("--tests", nargs="+", help="the test selection for every mutant (default: per file)")
    parser.add_argument("--max-mutants", type=int, help="run a random sample of this many (per --seed)")
    parser.add_argument("--seed", type=int, default=0, help="of the sample")
    parser.add_argument("--operators", nargs="+", help="only these operators (e.g. cmp drop-operand)")
    parser.add_argument("--timeout", type=float, help="seconds per mutant (default: 3 x the cold baseline)")
    parser.add_argument("--jobs", type=int, default=1, help="mutants at a time (default 1)")
    parser.add_argument("--results", type=Path, default=REPO / "out" / "mutation.csv", help="resumable CSV")
    parser.add_argument(
        "--retest",
        nargs="+",
        metavar="STATUS",
        help="run again only the recorded mutants with these statuses (e.g. survived error), nothing new",
    )
    parser.add_argument("--no-seed-cache", action="store_true", help="every mutant compiles from scratch")
    parser.add_argument("--workdir", type=Path, help="where the copies go (default: a temporary directory)")
    parser.add_argument("--list", action="store_true", help="print the selected mutants and stop")
    parser.add_argument(
        "--late",
        nargs="+",
        help="test files run last in every selection; the summary then also gives the score without them "
        "(a mutant whose first failure is in one of them passed every other test): a before/after in one run",
    )
    args = parser.parse_args(argv)

    files = repository_files(REPO)
    work = Path(args.workdir or tempfile.mkdtemp(prefix="lagav-mutation-"))
    work.mkdir(parents=True, exist_ok=True)
    pristine = work / "pristine"
    shutil.rmtree(pristine, ignore_errors=True)
    make_copy(REPO, pristine, files)  # the snapshot every mutant starts from
    try:
        targets = [Target.parse(spec) for spec in args.files]
        mutants = [m for t in targets for m in mutants_for(t, pristine)]
        if args.operators:
            mutants = [m for m in mutants if m.operator in args.operators]
        if args.max_mutants is not None and args.max_mutants < len(mutants):
            mutants = sorted(
                random.Random(args.seed).sample(mutants, args.max_mutants), key=lambda m: (m.path, m.line)
            )
        if args.list:
            for m in mutants:
                print(m.describe())
            print(f"{len(mutants)} mutants")
            return 0
        rows = load_results(args.results)
        if args.retest:
            todo = [m for m in mutants if m.key in rows and rows[m.key]["status"] in args.retest]
        else:
            todo = [m for m in mutants if m.key not in rows]
        print(f"{len(mutants)} mutants selected, {len(todo)} to run; copies in {work}", flush=True)
        if not todo:
            summarize(mutants, rows, pristine, args.late)
            return 0
        workers = [Worker(k, work, files, REPO) for k in range(max(1, args.jobs))]
        union: list[str] = []
        for rel in dict.fromkeys(m.path for m in todo):
            union += [t for t in tests_for(rel, pristine, args.tests, args.late) if t not in union]
        timeout = args.timeout
        for w in workers:  # sequential: the baselines compile everything once per copy
            status, seconds, detail = w.baseline(union, timeout=3600)
            print(f"baseline in {w.root.name}: {status} in {seconds:.0f} s ({' '.join(union)})", flush=True)
            if status != "survived":
                print(f"the unmutated copy fails its tests ({detail}): fix that first", file=sys.stderr)
                return 2
            timeout = timeout or max(120.0, 3 * seconds)
        lock = threading.Lock()
        free = list(workers)
        counter = iter(range(1, len(todo) + 1))
        started = time.perf_counter()

        def one(mutant: Mutant) -> None:
            with lock:
                worker = free.pop()
            try:
                tests = tests_for(mutant.path, pristine, args.tests, args.late)
                status, seconds, detail = worker.run(mutant, tests, timeout, seed=not args.no_seed_cache)
            finally:
                with lock:
                    free.append(worker)
            with lock:
                rows[mutant.key] = dict(
                    key=mutant.key, file=mutant.path, line=mutant.line, operator=mutant.operator,
                    original=mutant.original, replacement=mutant.replacement, status=status,
                    seconds=f"{seconds:.1f}", detail=detail,
                )  # fmt: skip
                write_results(args.results, rows)
                k = next(counter)
                elapsed = time.perf_counter() - started
                print(
                    f"[{k}/{len(todo)} {elapsed:.0f} s] {status:8s} {seconds:5.1f} s  {mutant.describe()}",
                    flush=True,
                )

        with ThreadPoolExecutor(max_workers=len(workers)) as pool:
            list(pool.map(one, todo))
        summarize(mutants, rows, pristine, args.late)
        print(
            f"results: {args.results}; wall time {time.perf_counter() - started:.0f} s (after the baselines)"
        )
        return 0
    finally:
        if args.workdir is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
