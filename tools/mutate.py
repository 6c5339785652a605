#!/usr/bin/env python3
"""A small mutation harness: does the test suite notice when the code is changed a little?

Each mutant is ONE textual change to one source file (a comparison flipped or weakened, an
arithmetic or boolean operator swapped, a constant changed, a ``not`` dropped), applied to a
private copy of ``src/`` (the checkout is never touched, so work can go on beside a run), then
the given tests run against the copy; a failing run (or a timeout) kills the mutant, a passing
run lets it survive. Tokens are
found with ``tokenize``, so strings, comments and docstrings are never mutated; lines that
build an error message (``raise``) are skipped, since those changes are not behavioural.

SYNOPSIS
    $ python tools/mutate.py src/raycam/geometry/procrustes.py -- tests/geometry
    $ python tools/mutate.py src/raycam/pose/absolute.py --max 15 --seed 1 -- tests/pose/test_absolute.py
    $ python tools/mutate.py src/raycam/triangulate.py --list          # the candidate mutants only

Run it outside CI: every mutant is a full run of the given tests. A separate bytecode cache
per run (PYTHONPYCACHEPREFIX) keeps a stale .pyc of the unmutated file from being used.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
import tokenize
from dataclasses import asdict, dataclass
from pathlib import Path

# operator -> its replacements (each replacement is one mutant)
SWAPS = {
    "<": ["<=", ">"], "<=": ["<", ">"], ">": [">=", "<"], ">=": [">", "<"],
    "==": ["!="], "!=": ["=="],
    "+": ["-"], "-": ["+"], "*": ["/"], "/": ["*"], "//": ["/"], "**": ["*"],
    "and": ["or"], "or": ["and"],
    "True": ["False"], "False": ["True"],
    "min": ["max"], "max": ["min"],
}


@dataclass
class Mutant:
    line: int
    col: int
    old: str
    new: str
    text: str  # the mutated line, for the report
    killed: bool | None = None
    seconds: float = 0.0


def _number_mutations(tok: str) -> list[str]:
    try:
        v = float(tok.replace("_", ""))
    except ValueError:
        return []
    if "j" in tok.lower():
        return []
    if v == 0:
        return ["1"]
    if v == 1:
        return ["2", "0"]
    return [repr(v * 2) if "." in tok or "e" in tok.lower() else str(int(v) + 1)]


def candidates(source: str) -> list[Mutant]:
    lines = source.splitlines(keepends=True)
    out: list[Mutant] = []
    toks = list(tokenize.generate_tokens(io.StringIO(source).readline))
    for i, t in enumerate(toks):
        row, col = t.start
        if row > len(lines):
            break
        line = lines[row - 1]
        prev = toks[i - 1].string if i else ""
        nxt = toks[i + 1].string if i + 1 < len(toks) else ""
        if t.string in ("*", "**") and (prev in ("(", ",", "[", "{", "", "lambda") or nxt in (",", ")")):
            continue  # unpacking or a keyword-only marker, not arithmetic
        stripped = line.strip()
        if stripped.startswith(("raise ", "assert ", "def ", "class ", "@", "import ", "from ")):
            continue
        if t.type == tokenize.OP or (t.type == tokenize.NAME and t.string in SWAPS):
            for new in SWAPS.get(t.string, []):
                out.append(Mutant(row, col, t.string, new, ""))
        elif t.type == tokenize.NAME and t.string == "not":
            out.append(Mutant(row, col, "not ", "", ""))
        elif t.type == tokenize.NUMBER:
            for new in _number_mutations(t.string):
                out.append(Mutant(row, col, t.string, new, ""))
    for m in out:
        line = lines[m.line - 1]
        m.text = (line[:m.col] + m.new + line[m.col + len(m.old):]).strip()
    return [m for m in out if lines[m.line - 1][m.col:m.col + len(m.old)] == m.old]


def apply(source: str, m: Mutant) -> str:
    lines = source.splitlines(keepends=True)
    line = lines[m.line - 1]
    lines[m.line - 1] = line[:m.col] + m.new + line[m.col + len(m.old):]
    return "".join(lines)


def run_tests(test_args: list[str], timeout: float, env: dict) -> tuple[bool, float]:
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *test_args],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=timeout)
        ok = r.returncode == 0
    except subprocess.TimeoutExpired:
        ok = False  # a mutant that hangs the tests is caught
    return ok, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                usage="%(prog)s SOURCE [options] -- PYTEST-ARGS")
    p.add_argument("source", help="the Python file to mutate")
    p.add_argument("--max", type=int, default=20, help="mutants to try, sampled with --seed (default 20)")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument("--lines", help="only mutate lines in this range, e.g. 40-120")
    p.add_argument("--timeout", type=float, default=600.0, help="seconds per test run (default 600)")
    p.add_argument("--list", action="store_true", help="print the sampled mutants and stop")
    p.add_argument("--json", help="write the results here")
    argv = list(sys.argv[1:] if argv is None else argv)
    tests = argv[argv.index("--") + 1:] if "--" in argv else []
    args = p.parse_args(argv[:argv.index("--")] if "--" in argv else argv)
    args.tests = tests
    src = Path(args.source)
    original = src.read_text()
    muts = candidates(original)
    if args.lines:
        lo, hi = (int(x) for x in args.lines.split("-"))
        muts = [m for m in muts if lo <= m.line <= hi]
    random.Random(args.seed).shuffle(muts)
    muts = sorted(muts[: args.max], key=lambda m: (m.line, m.col))
    if args.list:
        for m in muts:
            print(f"{src}:{m.line}: {m.old!r} -> {m.new!r}   {m.text}")
        return 0
    if not args.tests:
        p.error("give the tests to run after --")
    repo = Path(__file__).resolve().parents[1]
    rel = src.resolve().relative_to(repo / "src")
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "src"
        shutil.copytree(repo / "src", copy, ignore=shutil.ignore_patterns("__pycache__"))
        target = copy / rel
        env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
        ok, base = run_tests(args.tests, args.timeout, dict(env, PYTHONPYCACHEPREFIX=os.path.join(tmp, "base")))
        if not ok:
            print("the tests fail on the unmutated code; fix that first", file=sys.stderr)
            return 2
        print(f"baseline: tests pass in {base:.1f} s; {len(muts)} mutants of {src}", flush=True)
        for k, m in enumerate(muts):
            target.write_text(apply(original, m))
            survived, m.seconds = run_tests(args.tests, max(args.timeout, 5 * base),
                                            dict(env, PYTHONPYCACHEPREFIX=os.path.join(tmp, str(k))))
            m.killed = not survived
            target.write_text(original)
            print(f"{'killed  ' if m.killed else 'SURVIVED'} {src}:{m.line}: {m.old!r} -> {m.new!r}   {m.text}",
                  flush=True)
    killed = sum(bool(m.killed) for m in muts)
    print(f"score: {killed}/{len(muts)} killed ({100 * killed / max(len(muts), 1):.0f} %)")
    if args.json:
        Path(args.json).write_text(json.dumps({"source": str(src), "tests": args.tests, "seed": args.seed,
                                               "mutants": [asdict(m) for m in muts]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
