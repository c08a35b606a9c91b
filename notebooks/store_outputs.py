"""Execute the notebooks and store their outputs, so that a reader on the web sees them.

``.venv/bin/python notebooks/store_outputs.py [NAME.ipynb ...]`` runs each notebook (default:
all of ``notebooks/*.ipynb``) top to bottom in a kernel of this interpreter, in ``notebooks/``,
with ``MPLBACKEND=Agg`` (the full runs, not ``QUADMANIP_NOTEBOOK_FAST``), as
``tests/test_notebooks.py`` runs them, and writes it back with its outputs. A Meshcat page
(an ``<iframe srcdoc=...>`` of :mod:`quadmanip.visualization`, 1 MB and more: Meshcat's
JavaScript and the meshes) is not stored: its output is replaced by a line saying so, so the
stored notebooks hold text and PNG figures only (see :data:`MAX_OUTPUT_BYTES`).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import nbformat
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

NOTEBOOK_DIR = Path(__file__).resolve().parent
KERNEL_NAME = "quadmanip-store"
MAX_OUTPUT_BYTES = 1_000_000
"""Largest output a stored notebook keeps; a larger one (a Meshcat page) is replaced."""
PAGE_NOTE = (
    "<p><i>(Meshcat view of {size:.1f} MB not stored in the notebook: run the cell to see "
    "it.)</i></p>"
)


def _output_bytes(output) -> int:
    return len(json.dumps(output.get("data", {})))


def _drop_pages(nb) -> int:
    """Replace every output larger than :data:`MAX_OUTPUT_BYTES` by :data:`PAGE_NOTE`;
    returns how many were replaced."""
    replaced = 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        for k, output in enumerate(cell.outputs):
            size = _output_bytes(output)
            if size > MAX_OUTPUT_BYTES:
                cell.outputs[k] = nbformat.v4.new_output(
                    "display_data", data={"text/html": PAGE_NOTE.format(size=size / 1e6)}
                )
                replaced += 1
        cell.metadata.pop("execution", None)  # timestamps: every run would differ
    return replaced


def store(path: Path, kernel_dir: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    km = KernelManager(kernel_name=KERNEL_NAME,
                       kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(kernel_dir)]))
    client = NotebookClient(nb, km=km, timeout=900, startup_timeout=60,
                            resources={"metadata": {"path": str(NOTEBOOK_DIR)}})
    client.execute()
    replaced = _drop_pages(nb)
    nb.metadata.pop("widgets", None)
    nbformat.validate(nb)
    nbformat.write(nb, path)
    print(f"{path.name}: stored, {replaced} Meshcat page(s) left out, "
          f"{path.stat().st_size / 1e3:.0f} kB")


def main(names: list[str]) -> None:
    paths = [NOTEBOOK_DIR / n for n in names] or sorted(NOTEBOOK_DIR.glob("*.ipynb"))
    with tempfile.TemporaryDirectory() as tmp:
        spec_dir = Path(tmp) / KERNEL_NAME
        spec_dir.mkdir()
        spec = {
            "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
            "display_name": "quadmanip", "language": "python", "env": {"MPLBACKEND": "Agg"},
        }
        (spec_dir / "kernel.json").write_text(json.dumps(spec))
        for path in paths:
            store(path, Path(tmp))


if __name__ == "__main__":
    main(sys.argv[1:])
