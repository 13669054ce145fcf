#!/usr/bin/env python3
"""Executes a notebook headless (nbclient) and checks its figures: every
cell must run without error, and every figure the notebook saves must
exist as a non-empty PNG and show as an image output.

    python3 examples/notebooks/run_notebook.py examples/notebooks/paper.ipynb

Exit 0 when it ran and every figure is there, 1 otherwise (naming the
cell or the figure). The executed copy goes to $NOTEBOOK_FIGURES (a
temporary folder by default) beside its figures; the notebook in the
repository keeps no outputs.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

#: The figures paper.ipynb saves.
FIGURES = ("e1_e3", "gain_sweep", "identification", "live_session")


def main() -> int:
    if len(sys.argv) != 2:
        print("usage: run_notebook.py NOTEBOOK.ipynb", file=sys.stderr)
        return 2
    source = Path(sys.argv[1])
    if not source.is_file():
        print(f"run_notebook.py: {source}: no such notebook", file=sys.stderr)
        return 2
    out = Path(os.environ.get("NOTEBOOK_FIGURES") or tempfile.mkdtemp(prefix="notebook-"))
    out.mkdir(parents=True, exist_ok=True)
    os.environ["NOTEBOOK_FIGURES"] = str(out)
    os.environ.setdefault("BALANCE_RIG_REPO", str(source.resolve().parent))
    nb = nbformat.read(source, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(out)}})
    try:
        client.execute()
    except CellExecutionError as e:
        print(f"run_notebook.py: {source}: a cell failed:\n{e}", file=sys.stderr)
        return 1
    finally:
        nbformat.write(nb, out / source.name)
    images = sum(1 for c in nb.cells if c.cell_type == "code"
                 for o in c.get("outputs", []) if "image/png" in o.get("data", {}))
    missing = [f for f in FIGURES if not (out / f"{f}.png").is_file() or (out / f"{f}.png").stat().st_size == 0]
    if missing:
        print(f"run_notebook.py: {source}: figures not saved in {out}: {', '.join(missing)}", file=sys.stderr)
        return 1
    if images < len(FIGURES):
        print(f"run_notebook.py: {source}: {images} image outputs, expected {len(FIGURES)}", file=sys.stderr)
        return 1
    print(f"run_notebook.py: {source}: every cell ran; figures {', '.join(FIGURES)} in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
