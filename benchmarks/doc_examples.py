#!/usr/bin/env python
"""The documented example outputs, from the commands the docs show.

  python benchmarks/doc_examples.py                    # run every example, compare with the docs
  python benchmarks/doc_examples.py --write            # rewrite the marked blocks with the outputs
  python benchmarks/doc_examples.py NAME ... --out DIR # some examples; full outputs in DIR/NAME.txt

A documented example is a fenced block right after an HTML comment `<!-- example: NAME -->` in
a file of docs/ (or README.md). Its first line is the command, `$ unimate ...`, exactly as a
reader types it in the repository root; the lines after it are the lines of the command's output
(stdout and stderr) that start with one of the example's `keep` prefixes, in order. EXAMPLES
below lists every example; `tests/test_doc_examples.py` checks that the markers and this list
agree (fast) and that the blocks match what the commands print now (slow, `make test-slow`).

Each command runs as `python -m unimate_jax.cli ...` on the bundled default model and assets,
with a fixed `--seed`, in a scratch folder where `unimate_jax` links to this checkout's package
(so the asset paths of the docs resolve and the outputs land in the scratch folder).

Comparing a block with an output (`compare`): the words, punctuation and file names exactly;
every number that is a duration (followed by `s`, `ms`, `clips/s`, `s/clip`) is skipped, and so
are `time:` and `progress:` lines (machine-dependent). Integers (joint, segment, frame counts)
compare exactly. Decimal numbers (skate, slide, seam ratios) compare after rounding to 2
decimals, within 0.01: a command is deterministic for a fixed seed on one machine (same XLA
build, same CPU), but another CPU's kernels (AVX2 or AVX-512 dots, another summation order)
change float32 sums at the 1e-7 level, which 50 sampler steps and the foot-lock thresholds can
carry into the third decimal of a figure. A figure that moves by more than that is a real change
(a new model, a different sampler or foot lock): rerun with `--write` and read the diff.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import re
import shlex
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ("README.md", "docs")
MARKER = re.compile(r"^<!-- example: ([A-Za-z0-9_.-]+) -->\s*$")
PROMPT = "$ "
SKIPPED_LINES = ("time:", "progress:")
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
DURATION = re.compile(r"\s*(?:ms|s|clips/s|s/clip)\b")
DECIMALS, TOLERANCE = 2, 0.01


@dataclasses.dataclass(frozen=True)
class Example:
    doc: str  # the file holding its marked block, relative to the repository root
    command: str  # as the doc shows it, without the `$ `
    keep: tuple[str, ...]  # the output lines shown: those starting with one of these


EXAMPLES: dict[str, Example] = {
    "animate-foot-lock": Example(
        "docs/animate.md",
        'unimate animate --asset unimate_jax/assets/demo_quadruped.glb --prompt "a fox walks forward" '
        "--out fox.glb --seed 0 --foot-lock",
        ("foot lock",)),
    "inbetween-foot-lock": Example(
        "docs/applications.md",
        "unimate inbetween --asset unimate_jax/assets/demo_quadruped.glb --from rest --at 0,59 "
        '--prompt "a fox walks forward" --out walk.glb --seed 0 --foot-lock',
        ("foot lock",)),
    "chain-joins": Example(
        "docs/applications.md",
        'unimate animate --asset unimate_jax/assets/demo_quadruped.glb --prompt "walks forward" '
        '--prompt "turns to the left" --prompt "jumps" --chain --out chain.glb --seed 0',
        ("chain:", "joins")),
}


# --- the marked blocks in the docs -------------------------------------------------------------

def doc_files(root: pathlib.Path = ROOT) -> list[pathlib.Path]:
    out = []
    for entry in DOCS:
        p = root / entry
        out += sorted(p.glob("*.md")) if p.is_dir() else [p]
    return out


def find_blocks(root: pathlib.Path = ROOT) -> dict[str, list[tuple[str, int, int]]]:
    """NAME -> [(doc, first line, end line) of the block's content, 0-based, end exclusive], one
    entry per marker (a name marked twice has two). Raises ValueError for a marker not followed
    by a fenced block."""
    found: dict[str, list[tuple[str, int, int]]] = {}
    for path in doc_files(root):
        lines = path.read_text().splitlines()
        rel = str(path.relative_to(root))
        for i, line in enumerate(lines):
            m = MARKER.match(line)
            if not m:
                continue
            if i + 1 >= len(lines) or not lines[i + 1].startswith("```"):
                raise ValueError(f"{rel}:{i + 1}: marker {m.group(1)!r} is not followed by a ``` block")
            end = next((k for k in range(i + 2, len(lines)) if lines[k].startswith("```")), None)
            if end is None:
                raise ValueError(f"{rel}:{i + 2}: the block of {m.group(1)!r} is not closed")
            found.setdefault(m.group(1), []).append((rel, i + 2, end))
    return found


def read_block(name: str, root: pathlib.Path = ROOT) -> list[str]:
    doc, start, end = find_blocks(root)[name][0]
    return (root / doc).read_text().splitlines()[start:end]


def write_block(name: str, block: list[str], root: pathlib.Path = ROOT) -> None:
    doc, start, end = find_blocks(root)[name][0]
    path = root / doc
    text = path.read_text()
    lines = text.splitlines()
    lines[start:end] = block
    path.write_text("\n".join(lines) + ("\n" if text.endswith("\n") else ""))


# --- running an example ------------------------------------------------------------------------

def argv(command: str) -> list[str]:
    words = shlex.split(command)
    if not words or words[0] != "unimate":
        raise ValueError(f"an example command starts with `unimate`: {command!r}")
    return [sys.executable, "-m", "unimate_jax.cli"] + words[1:]


def run(name: str, scratch: pathlib.Path | None = None) -> str:
    """The command's whole output (stdout then stderr) in a scratch folder; raises on a non-zero
    exit."""
    ex = EXAMPLES[name]
    with tempfile.TemporaryDirectory(prefix=f"doc-{name}-") as tmp:
        work = pathlib.Path(scratch or tmp)
        work.mkdir(parents=True, exist_ok=True)
        link = work / "unimate_jax"
        if not link.exists():
            link.symlink_to(ROOT / "unimate_jax", target_is_directory=True)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
        out = subprocess.run(argv(ex.command), cwd=work, env=env, capture_output=True, text=True)
    text = out.stdout + out.stderr
    if out.returncode:
        raise RuntimeError(f"{name}: `{ex.command}` exited {out.returncode}:\n{text}")
    return text


def block_of(name: str, output: str) -> list[str]:
    """The documented block for `output`: the command, then the kept lines."""
    ex = EXAMPLES[name]
    kept = [line.rstrip() for line in output.splitlines() if line.startswith(ex.keep)]
    return [PROMPT + ex.command] + kept


# --- comparing a documented block with a fresh one ---------------------------------------------

def _parts(line: str) -> tuple[str, list[tuple[str, bool]]]:
    """(the line with every number replaced by `#`, [(number, is a duration)])."""
    nums = [(m.group(0), bool(DURATION.match(line, m.end()))) for m in NUMBER.finditer(line)]
    return NUMBER.sub("#", line), nums


def _close(a: str, b: str) -> bool:
    if "." not in a and "e" not in a.lower() and "." not in b and "e" not in b.lower():
        return int(a) == int(b)
    return abs(round(float(a), DECIMALS) - round(float(b), DECIMALS)) <= TOLERANCE + 1e-9


def compare(documented: list[str], fresh: list[str]) -> list[str]:
    """What differs between a block in the docs and the block of a fresh output (empty: they
    agree, as the module docstring says)."""
    keep = lambda lines: [x.rstrip() for x in lines if not x.lstrip().startswith(SKIPPED_LINES)]
    documented, fresh = keep(documented), keep(fresh)
    if len(documented) != len(fresh):
        return [f"{len(documented)} lines documented, {len(fresh)} printed:\n  docs: "
                + "\n        ".join(documented) + "\n  now:  " + "\n        ".join(fresh)]
    problems = []
    for d, f in zip(documented, fresh):
        (dt, dn), (ft, fn) = _parts(d), _parts(f)
        if dt != ft or len(dn) != len(fn):
            problems.append(f"text differs:\n  docs: {d}\n  now:  {f}")
            continue
        bad = [(a, b) for (a, dur), (b, _) in zip(dn, fn) if not dur and not _close(a, b)]
        if bad:
            problems.append(f"figures differ ({', '.join(f'{a} -> {b}' for a, b in bad)}):\n"
                            f"  docs: {d}\n  now:  {f}")
    return problems


def main(argv_: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help=f"examples (default: all: {', '.join(EXAMPLES)})")
    ap.add_argument("--write", action="store_true", help="rewrite the marked blocks in the docs")
    ap.add_argument("--out", type=pathlib.Path, help="write each command's whole output to OUT/NAME.txt")
    args = ap.parse_args(argv_)
    names = args.names or list(EXAMPLES)
    unknown = [n for n in names if n not in EXAMPLES]
    if unknown:
        ap.error(f"unknown example(s) {unknown}; known: {list(EXAMPLES)}")
    failed = 0
    for name in names:
        output = run(name)
        if args.out:
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / f"{name}.txt").write_text(output)
        fresh = block_of(name, output)
        print(f"== {name} ({EXAMPLES[name].doc})\n" + "\n".join(fresh), flush=True)
        if args.write:
            write_block(name, fresh)
            print(f"wrote the block of {name} in {EXAMPLES[name].doc}")
            continue
        problems = compare(read_block(name), fresh)
        for p in problems:
            print(f"DRIFT {name}: {p}")
        failed += bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
