"""examples/quickstart.ipynb executes top to bottom (nbclient) and shows a video and PNG figures.

Skipped when the ``[notebook]`` extra is missing or there is no OpenGL context (the notebook
renders videos).
"""
import os
import re
from pathlib import Path

import pytest

from robots_nash.render.glbackend import gl_status

try:
    import nbclient
    import nbformat
except ImportError as exc:  # the [notebook] extra is not installed
    pytest.skip(f"needs the [notebook] extra ({exc})", allow_module_level=True)
pytest.importorskip("ipykernel")  # the kernel nbclient starts

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "examples" / "quickstart.ipynb"
GL_OK, GL_REASON = gl_status()


def outputs(nb) -> list[dict]:
    return [out for cell in nb.cells if cell.cell_type == "code" for out in cell.get("outputs", [])]


def test_notebook_is_stored_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert outputs(nb) == [] and all(c.get("execution_count") is None for c in nb.cells if c.cell_type == "code")


@pytest.mark.slow
@pytest.mark.skipif(not GL_OK, reason=f"no OpenGL context: {GL_REASON}")
def test_quickstart_executes_and_shows_video_and_png(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBOTS_NASH_OUT", str(tmp_path))  # the kernel inherits it: outputs go there
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outs = outputs(nb)
    assert not [o for o in outs if o.get("output_type") == "error"]
    html = [o["data"]["text/html"] for o in outs if "text/html" in o.get("data", {})]
    videos = [h for h in html if "<video" in h and "data:video/mp4;base64," in h]
    assert len(videos) == 2  # one per scenario, embedded
    assert any("<table>" in h and "data:image/png;base64," in h for h in html)  # RunRecord's repr: table + plot
    pngs = [o for o in outs if "image/png" in o.get("data", {})]
    assert len(pngs) >= 9  # 4 figures per show(), and the poster
    for scenario in ("cournot", "coverage"):
        for name in ("video.mp4", "final.png", "poster.png"):
            assert (tmp_path / scenario / name).is_file()
    # the Cournot run lasts long enough to converge: its record's text (the cell's plain-text result)
    (cournot,) = [o["data"]["text/plain"] for o in outs if o.get("output_type") == "execute_result"
                  and o["data"].get("text/plain", "").startswith("RunRecord: N = 5 robots")]
    final = float(re.search(r"final error max_i \|\|x_i - x_i\*\|\| = (\S+);", cournot).group(1))
    assert final < 1e-3, cournot
    assert float(re.search(r"1e-3: (\S+) s", cournot).group(1)) < 60.0  # reached within the run, and stays
