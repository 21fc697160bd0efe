"""The documented example outputs (`benchmarks/doc_examples.py`): the markers in the docs and the
script's list agree (fast), and every marked block matches what its command prints now (slow:
`make test-slow`; it runs the commands on the bundled model, about a minute on 2 cores)."""
from __future__ import annotations

import importlib.util
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _load():
    spec = importlib.util.spec_from_file_location("doc_examples", ROOT / "benchmarks" / "doc_examples.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


docx = _load()


def test_markers_and_examples_agree():
    blocks = docx.find_blocks()
    assert sorted(set(blocks) - set(docx.EXAMPLES)) == [], "markers without an example in the script"
    assert sorted(set(docx.EXAMPLES) - set(blocks)) == [], "examples in the script without a marker"
    for name, places in blocks.items():
        assert len(places) == 1, f"{name} is marked {len(places)} times: {places}"
        doc, start, end = places[0]
        assert doc == docx.EXAMPLES[name].doc, f"{name} is marked in {doc}, the script says {docx.EXAMPLES[name].doc}"
        block = docx.read_block(name)
        assert block and block[0] == docx.PROMPT + docx.EXAMPLES[name].command, \
            f"{doc}: the block of {name} does not start with the script's command"
        assert not any(line.startswith(docx.PROMPT) for line in block[1:]), f"{name}: one command per block"
        docx.argv(docx.EXAMPLES[name].command)  # starts with `unimate`, parses as a shell line


def test_compare_rules():
    doc = ["$ unimate x", "foot lock fox.glb: 4 contact joints, 6 segments, skate 0.911 -> 0.586, "
           "slide 0.1239 -> 0.1017 L; 138 ms", "time: sample 6.14 s; total 10.70 s"]
    same = [doc[0], doc[1].replace("138 ms", "912 ms").replace("0.1017", "0.1051"),
            "time: sample 9.99 s; total 99.0 s"]
    assert docx.compare(doc, same) == []  # durations and time: lines skipped, 2 decimals within 0.01
    assert docx.compare(doc, [doc[0], doc[1].replace("0.586", "0.61")])  # a figure moved
    assert docx.compare(doc, [doc[0], doc[1].replace("6 segments", "7 segments")])  # counts exact
    assert docx.compare(doc, [doc[0], doc[1].replace("fox.glb", "walk.glb")])  # text exact
    assert docx.compare(doc, [doc[0]])  # a line missing


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(docx.EXAMPLES))
def test_documented_block_matches_the_command(name):
    fresh = docx.block_of(name, docx.run(name))
    problems = docx.compare(docx.read_block(name), fresh)
    assert not problems, (f"{docx.EXAMPLES[name].doc} drifted from `{docx.EXAMPLES[name].command}` "
                          "(rerun `python benchmarks/doc_examples.py --write` after checking why):\n"
                          + "\n".join(problems))


def test_readme_lists_every_command():
    """README's command table has a row for every command `unimate` dispatches (cli.COMMANDS)."""
    from unimate_jax.cli import COMMANDS

    readme = (ROOT / "README.md").read_text()
    rows = {line.split("`")[1].split()[1] for line in readme.splitlines()
            if line.startswith("| `unimate ") and len(line.split("`")[1].split()) > 1}
    assert sorted(set(COMMANDS) - rows) == [], "commands missing from README's table"
    assert sorted(rows - set(COMMANDS)) == [], "README rows for commands that do not exist"
