"""The notebooks execute top to bottom in a fresh kernel (nbclient, the `python3` kernel).

jupyter_client starts a kernelspec whose command is `python` with `sys.executable`, so the kernel
runs in the interpreter that runs pytest (the venv's). The notebook is executed in memory from
`notebooks/`, as Jupyter would start it; the file on disk is not modified.

The execution test is marked slow (`make test-slow`): the notebook compiles six train steps,
about 4 minutes on an idle 2-core CPU the first time (2 with the XLA cache warm), and far longer
while a training job shares the machine.
"""
from __future__ import annotations

import pathlib

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "attention_variants.ipynb"
VARIANTS = ("full", "no_graph_bias", "linear_rope", "no_spec_rope", "cross_attention", "fused")


def _text(output) -> str:
    if output.output_type == "stream":
        return output.text
    if output.output_type in ("execute_result", "display_data"):
        return output.get("data", {}).get("text/plain", "")
    return ""


@pytest.mark.slow
def test_attention_variants_notebook_executes_and_compares_every_variant():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=3600,
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()  # raises CellExecutionError (with the traceback) if a cell fails

    code = [cell for cell in nb.cells if cell.cell_type == "code"]
    outputs = [o for cell in code for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    # The loss table: a header line, then one row per variant (a cell's text joined, as the
    # kernel may split one print into several stream messages).
    texts = ["".join(_text(o) for o in cell.get("outputs", [])) for cell in code]
    table = next((t for t in texts if "vs full (paired)" in t), None)
    assert table is not None, "the loss table was not printed"
    lines = table[table.index("variant"):].splitlines()
    rows = {line.split()[0]: line.split() for line in lines[1:len(VARIANTS) + 1]}
    assert set(rows) == set(VARIANTS), lines
    for name in VARIANTS:
        loss = float(rows[name][3])  # mean loss of the last steps
        assert 0.0 < loss < 100.0, rows[name]
    # The loss curves and the attention maps were drawn.
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 2
    joined = "".join(_text(o) for o in outputs)
    assert "attention mass on joints within one hop" in joined
    # xla and fused are one model with two kernels: they agree to float rounding.
    for key in ("max |loss(full) - loss(fused)| over the training steps:", "kernel max |xla - fused|:"):
        assert key in joined, key
        assert float(joined.split(key)[1].split()[0]) < 1e-3, key


def test_attention_variants_notebook_is_valid_and_names_every_variant():
    """The cheap part, in the default run: valid nbformat, every variant trained, no stored
    outputs (the notebook is kept as source; its numbers come from running it)."""
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    source = "\n".join(cell.source for cell in nb.cells if cell.cell_type == "code")
    for name in VARIANTS:
        assert f'"{name}"' in source, name
    assert "return_attention=True" in source and "train_and_evaluate" in source
    assert all(not cell.get("outputs") for cell in nb.cells if cell.cell_type == "code")
