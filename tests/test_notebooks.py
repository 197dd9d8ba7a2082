"""Every notebook in ``notebooks/`` runs headless and is stored without outputs.

Each ``notebooks/*.ipynb`` is picked up automatically (a new notebook is tested as soon as
it lands) and executed top to bottom with nbclient in a fresh ``python3`` kernel of the
current interpreter, with ``JAXDPI_NOTEBOOK_SMALL=1`` (the notebooks shrink their settings
under it), the repository first on ``PYTHONPATH`` (so the kernel imports this checkout's
``jaxdpi``) and a temporary working directory (whatever a notebook writes lands there).
Any cell error fails the test, as does a cell running past ``CELL_TIMEOUT`` seconds.
The selected notebooks run in one go, and each notebook's test reports its own result.

When the whole suite runs, the notebooks start *in the background as soon as collection
is done* (``tests/conftest.py``: one kernel at a time, beside the main test process):
compiling, most of every test's and notebook's time, is single-threaded, so on a 2-core
machine the kernels use the core the serial suite leaves idle (measured: the suite's
wall time fell by about the notebooks' own time). Run alone (``-k notebook``, or this
file only) they run here, two kernels at a time. ``JAXDPI_NOTEBOOK_WORKERS`` overrides
both. The kernels get their environment explicitly, so the main process's is untouched.
"""

from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))
CELL_TIMEOUT = (
    600  # s, per cell (the slowest, the inhaler run, takes 2-5 min on a loaded 2-core CPU)
)


def _ids(paths):
    return [p.stem for p in paths]


def test_there_are_notebooks():
    assert NOTEBOOKS, "no notebooks found in notebooks/"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_is_stored_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    dirty = [
        k
        for k, cell in enumerate(nb.cells)
        if cell.cell_type == "code" and (cell.get("outputs") or cell.get("execution_count"))
    ]
    assert not dirty, (
        f"{path.name}: code cells {dirty} carry outputs or execution counts; clear them "
        f"before committing (e.g. `jupyter nbconvert --clear-output --inplace {path.name}`)"
    )
    assert nb.cells and nb.cells[0].cell_type == "markdown", f"{path.name}: no markdown intro"


def _workers() -> int:
    """Notebooks run at once: compiling (most of their time) is single-threaded, so two
    kernels on a 2-core machine take about half the wall time of one after the other."""
    env = os.environ.get("JAXDPI_NOTEBOOK_WORKERS")
    return max(1, int(env)) if env else max(1, min(2, os.cpu_count() or 1))


def kernel_env() -> dict:
    """The kernels' environment: this checkout first on PYTHONPATH, small settings, and no
    MPLBACKEND (the kernel's inline backend, as users get)."""
    env = dict(os.environ)
    pythonpath = env.get("PYTHONPATH")
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + pythonpath if pythonpath else "")
    env["JAXDPI_NOTEBOOK_SMALL"] = "1"
    env.pop("MPLBACKEND", None)
    return env


def wanted(items) -> list:
    """The notebooks whose ``test_notebook_runs_headless`` case is among ``items``."""
    return [
        item.callspec.params["path"]
        for item in items
        if getattr(item, "originalname", "") == "test_notebook_runs_headless"
    ]


def run_all(paths, tmp_root: Path, workers: int | None = None) -> dict:
    """Execute ``paths``; {path: error text or None}."""
    return asyncio.run(_run_all(paths, Path(tmp_root), workers))


async def _run_all(paths, tmp_root: Path, workers: int | None = None) -> dict:
    """Execute ``paths`` (at most ``workers`` kernels at once); {path: error or None}."""
    gate = asyncio.Semaphore(workers or _workers())
    env = kernel_env()

    async def one(path):
        async with gate:
            cwd = tmp_root / path.stem
            cwd.mkdir()
            nb = nbformat.read(path, as_version=4)
            client = nbclient.NotebookClient(
                nb,
                timeout=CELL_TIMEOUT,
                kernel_name="python3",
                resources={"metadata": {"path": str(cwd)}},
                allow_errors=False,
            )
            t0 = time.perf_counter()
            try:
                await client.async_execute(env=env)
            except nbclient.exceptions.CellTimeoutError as exc:
                return path, f"a cell ran past {CELL_TIMEOUT} s:\n{exc}"
            except nbclient.exceptions.CellExecutionError as exc:
                return path, f"a cell failed:\n{exc}"
            finally:
                print(f"{path.name}: {time.perf_counter() - t0:.0f} s")
            return path, None

    # the slowest first (most cells first as a proxy) so the last one to start is short
    order = sorted(paths, key=lambda p: -len(nbformat.read(p, as_version=4).cells))
    return dict(await asyncio.gather(*(one(p) for p in order)))


@pytest.fixture(scope="module")
def executed(request, tmp_path_factory):
    """Every selected notebook's result: from the background run that conftest started
    after collection, if it did, else run here now."""
    background = getattr(request.config, "_jaxdpi_notebooks", None)
    if background is not None:
        return background.result()  # waits for the kernels still running
    return run_all(wanted(request.session.items), tmp_path_factory.mktemp("notebooks"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_runs_headless(path, executed):
    error = executed[path]
    if error:
        pytest.fail(f"{path.name}: {error}", pytrace=False)


@pytest.mark.parametrize("mplbackend", [None, "svg"])
def test_figure_modules_keep_a_backend_the_caller_chose(mplbackend, monkeypatch):
    """jaxdpi's figure functions select Agg for file output, but not over a backend that
    was chosen already (Jupyter's inline one via MPLBACKEND): notebooks keep inline plots."""
    import subprocess
    import sys

    if mplbackend is None:
        monkeypatch.delenv("MPLBACKEND", raising=False)
    else:
        monkeypatch.setenv("MPLBACKEND", mplbackend)
    monkeypatch.setenv("PYTHONPATH", str(REPO))
    code = (
        "import matplotlib, jaxdpi.plot.microscale, jaxdpi.plot.pile\n"
        "from jaxdpi.plot.inhaler import _plt\n"
        "_plt()\n"
        "print(matplotlib.get_backend().lower())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == (mplbackend or "agg")
