"""Execute the notebooks and store their outputs, so that a reader on the web sees them.

``.venv/bin/python notebooks/store_outputs.py [NAME.ipynb ...]`` runs each notebook (default:
all of ``notebooks/*.ipynb``) top to bottom in a kernel of this interpreter, in ``notebooks/``,
with ``MPLBACKEND=Agg`` (the full runs, not ``QUADMANIP_NOTEBOOK_FAST``), as
``tests/test_notebooks.py`` runs them, and writes it back with its outputs. A Meshcat page
(an ``<iframe srcdoc=...>`` of :mod:`quadmanip.visualization`, 1 MB and more: Meshcat's
JavaScript and the meshes) is not stored: its output is replaced by a still of it (a PNG
that headless Chromium draws, when a ``chromium`` is on the PATH) and a line saying so, so
the stored notebooks hold text and PNG pictures only (see :data:`MAX_OUTPUT_BYTES`).
"""

from __future__ import annotations

import base64
import html
import io
import json
import re
import shutil
import subprocess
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
    "(Meshcat view of {size:.1f} MB not stored in the notebook: run the cell to see it{still}.)"
)
STILL_SIZE_PX = (720, 480)
"""Width and height of a Meshcat page's still [px]."""


def _output_bytes(output) -> int:
    return len(json.dumps(output.get("data", {})))


def _still_png(output) -> bytes | None:
    """A still of the Meshcat page in ``output`` (its iframe's ``srcdoc``) drawn by headless
    Chromium with software WebGL and no network, as a 128-colour PNG; ``None`` without a
    ``chromium`` or a page."""
    from PIL import Image

    chromium = shutil.which("chromium")
    match = re.search(r'srcdoc="([^"]*)"', output.get("data", {}).get("text/html", ""))
    if chromium is None or match is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        page, shot = Path(tmp) / "page.html", Path(tmp) / "still.png"
        page.write_text(html.unescape(match.group(1)), encoding="utf-8")
        width, height = STILL_SIZE_PX
        subprocess.run(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--proxy-server=127.0.0.1:9", "--hide-scrollbars",
             f"--user-data-dir={Path(tmp) / 'profile'}", f"--window-size={width},{height}",
             "--virtual-time-budget=4000", f"--screenshot={shot}", page.as_uri()],
            capture_output=True, timeout=300, check=False,
        )  # fmt: skip
        if not shot.is_file():
            return None
        buf = io.BytesIO()
        image = Image.open(shot).convert("RGB")
        image.convert("P", palette=Image.ADAPTIVE, colors=128).save(buf, "PNG", optimize=True)
        return buf.getvalue()


def _drop_pages(nb) -> int:
    """Replace every output larger than :data:`MAX_OUTPUT_BYTES` by its still
    (:func:`_still_png`) and :data:`PAGE_NOTE`; returns how many were replaced."""
    replaced = 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        for k, output in enumerate(cell.outputs):
            size = _output_bytes(output)
            if size > MAX_OUTPUT_BYTES:
                still = _still_png(output)
                note = PAGE_NOTE.format(size=size / 1e6,
                                        still="" if still is None else "; above: a still")
                data = {"text/plain": note}
                if still is not None:
                    data["image/png"] = base64.b64encode(still).decode("ascii")
                else:
                    data["text/html"] = f"<p><i>{html.escape(note)}</i></p>"
                cell.outputs[k] = nbformat.v4.new_output("display_data", data=data)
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
