import gc

import jax
import pytest

jax.config.update("jax_enable_x64", True)


#: Compiled programs are dropped once the process holds this many memory mappings. Linux
#: refuses a process more than vm.max_map_count (65530 by default); the largest single
#: test adds well under the 25 000 left (a whole DEM rollout: ~1100).
MAP_COUNT_LIMIT = 40_000


def _map_count():
    """Memory mappings this process holds now (lines of /proc/self/maps); 0 where there
    is no /proc (macOS, Windows: no such per-process limit to guard)."""
    try:
        with open("/proc/self/maps", "rb") as maps:
            return sum(1 for _ in maps)
    except OSError:
        return 0


@pytest.fixture(autouse=True)
def _release_compiled_programs():
    """Drop every compiled program when the process nears the kernel's mapping limit.

    Each XLA:CPU executable keeps ~600-1800 memory mappings (a DEM rollout: ~1100, its
    list set-up ~800; measured with /proc/self/maps: one r-x, one r-- and one rw- page
    per compiled kernel), and a process may hold at most vm.max_map_count of them (65530
    by default). The default suite compiles hundreds of programs in one process: on
    2026-12-21 it crossed the limit at 90 % and LLVM segfaulted inside a compile
    (tests/test_walls.py, twice, in fresh-clone .ci/run). ``jax.clear_caches()`` + a
    collection frees them all (measured: back to ~510 maps). Clearing after every
    module instead cost the suite 5 minutes of recompiles (16:46 -> 21:46), so it is
    done only past :data:`MAP_COUNT_LIMIT`, checked after each test (a read of
    /proc/self/maps, about a millisecond).
    """
    yield
    if _map_count() > MAP_COUNT_LIMIT:
        jax.clear_caches()
        gc.collect()


def pytest_collection_finish(session):
    """Start the selected notebooks' headless runs in the background (one kernel beside
    this process) when the run also holds other tests; tests/test_notebooks.py collects
    the results. Alone, the notebooks run in their own fixture (two kernels)."""
    import concurrent.futures
    import os
    import shutil
    import tempfile

    items = session.items
    nb_items = [i for i in items if i.path.name == "test_notebooks.py"]
    if not nb_items or len(nb_items) == len(items) or session.config.option.collectonly:
        return
    module = nb_items[0].module  # tests/test_notebooks.py, imported by collection
    paths = module.wanted(items)
    if not paths:
        return
    workers = int(os.environ.get("JAXDPI_NOTEBOOK_WORKERS", "1"))
    root = tempfile.mkdtemp(prefix="jaxdpi-notebooks-")
    session.config.add_cleanup(lambda: shutil.rmtree(root, ignore_errors=True))
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    session.config._jaxdpi_notebooks = pool.submit(module.run_all, paths, root, workers)
    pool.shutdown(wait=False)
