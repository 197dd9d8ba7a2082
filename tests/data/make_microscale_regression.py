"""Record the DF regression case: ``python tests/data/make_microscale_regression.py``.

Runs ``jaxdpi microscale`` on ``microscale_regression.toml`` (beside this file) and writes
``microscale_regression.json``: per point the DF and FPF per seed and speed (and their
counts of representative API), the stopping-rule outcome, with the commit, the command,
the date, the machine and the versions. This is a *regression* record (what this code
gave), not a validation (nothing here says the numbers are right). It refuses to
replace an existing record unless ``--force`` is given, and to record at all while
``jaxdpi/`` has uncommitted changes (the commit hash would not say what ran).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
CONFIG = HERE / "microscale_regression.toml"
RECORD = HERE / "microscale_regression.json"


def run_case(out_dir) -> tuple[dict, float]:
    """Run the case into ``out_dir``; ({point: observed values}, wall seconds)."""
    from jaxdpi.cli import main
    from jaxdpi.io.hdf5_results import read_results

    t0 = time.perf_counter()
    argv = ["microscale", "--config", str(CONFIG), "--out", str(out_dir)]
    if main(argv + ["--no-progress", "--no-plot"]) != 0:
        raise RuntimeError("jaxdpi microscale failed")
    wall = time.perf_counter() - t0
    return {
        k: observed(d)
        for k, d in read_results(Path(out_dir) / "results.h5").items()
        if not k.startswith("_")
    }, wall


def observed(d: dict) -> dict:
    """The recorded quantities of one point (plain lists; counts as ints)."""
    import numpy as np

    n_sim = int(d["attrs"]["n_sim"])
    df, fpf = np.asarray(d["df"]), np.asarray(d["fpf"])
    return {
        "seed": np.asarray(d["seed"]).tolist(),
        "speed": np.asarray(d["speed"]).tolist(),
        "n_sim": n_sim,
        "df": df.tolist(),
        "fpf": fpf.tolist(),
        # every simulated API stands for the same number of primaries here, so DF and
        # FPF are counts of simulated API over n_sim
        "detached_api": np.rint(df * n_sim).astype(int).tolist(),
        "fine_api": np.rint(fpf * n_sim).astype(int).tolist(),
        "n_clusters": np.asarray(d["n_clusters"]).astype(int).tolist(),
        "steps": np.asarray(d["steps"]).astype(int).tolist(),
        "settled": np.asarray(d["settled"]).astype(bool).tolist(),
        "t_end": np.asarray(d["t_end"]).tolist(),
    }


def _git(*args) -> str:
    return subprocess.run(
        ["git", *args], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.strip()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="replace an existing record")
    args = ap.parse_args(argv)
    if RECORD.exists() and not args.force:
        print(
            f"{RECORD} exists: pass --force to replace it (and say why in the commit)",
            file=sys.stderr,
        )
        return 2
    if _git("status", "--porcelain", "--", "jaxdpi"):
        print("jaxdpi/ has uncommitted changes: commit them first", file=sys.stderr)
        return 2
    sys.path.insert(0, str(REPO))
    import jax

    import jaxdpi
    from jaxdpi.scenarios.microscale import machine_description

    with tempfile.TemporaryDirectory() as tmp:
        points, wall = run_case(tmp)
    record = {
        "what": "regression record of a small fixed-seed microscale case: what this code "
        "gave at this commit, not a validation against the paper or experiment",
        "commit": _git("rev-parse", "HEAD"),
        # the tree of jaxdpi/ at that commit: the same after a rebase or squash merge
        "jaxdpi_tree": _git("rev-parse", "HEAD:jaxdpi"),
        "command": "python tests/data/make_microscale_regression.py "
        "(= jaxdpi microscale --config tests/data/microscale_regression.toml --out DIR "
        "--no-progress --no-plot)",
        "config_toml": CONFIG.read_text(),
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine_description(),
        "load_average_1min_at_end": round(os.getloadavg()[0], 1),  # wall_s depends on it
        "device": f"{jax.devices()[0].platform}/{jax.devices()[0].device_kind}",
        "jax_version": jax.__version__,
        "jaxdpi_version": jaxdpi.__version__,
        "wall_s": round(wall, 1),
        "points": points,
    }
    RECORD.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {RECORD} ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
