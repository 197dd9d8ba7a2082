"""LAMMPS side of the DEM speed benchmark (GRANULAR package, Debian's ``lmp``).

Runs the shared anchor inputs (``in.bench_a`` / ``in.bench_b`` and their data and
include files, see ``shared/anchors/README.md``) in a temporary copy, one MPI rank,
optionally pinned to one core with ``taskset``, and reads the throughput from the
LAMMPS log::

    Loop time of T on P procs for S steps with A atoms
    particle-steps / s = A * S / T          (setup excluded, as in the README)

This module imports neither jax nor LAMMPS (the ``jaxdpi`` package around it enables
JAX's x64 mode, as every jaxdpi import does)::

    from jaxdpi.io.lammps_reference import lammps_available, run_lammps
    if lammps_available():
        r = run_lammps("b", nsteps=2000, model="jkr", core=0, repeats=3)
        r["particle_steps_per_s_median"]

The command line is ``python benchmarks/lammps_reference.py``.

Where the anchors live: ``anchor_dir`` argument, else ``$JAXDPI_LAMMPS_ANCHORS``,
else ``<repo>/../shared/anchors/lammps``, else ``/work/shared/anchors/lammps``.
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import tempfile
from pathlib import Path

__all__ = ["lammps_available", "run_lammps", "parse_log", "find_anchor_dir", "LammpsError"]

WORKLOADS = {
    # workload: (input file, default model, allowed models)
    "a": ("in.bench_a", "full", ("full", "normal", "ghh")),
    "b": ("in.bench_b", "jkr", ("jkr", "dmt", "hertz")),
}

_LOOP = re.compile(
    r"^Loop time of\s+(\S+)\s+on\s+(\d+)\s+procs\s+for\s+(\d+)\s+steps\s+with\s+(\d+)\s+atoms",
    re.M,
)
_VERSION = re.compile(r"^LAMMPS \((.+?)\)", re.M)
_SECTION = re.compile(
    r"^(Pair|Bond|Kspace|Neigh|Comm|Output|Modify|Other)\s*\|(.*)\|\s*([\d.]+)\s*$", re.M
)
_THREADS = re.compile(r"with (\d+) MPI tasks x (\d+) OpenMP threads")


class LammpsError(RuntimeError):
    """LAMMPS failed, or its log could not be read."""


def _lmp_binary(lmp: str | None = None) -> str | None:
    return shutil.which(lmp or os.environ.get("LAMMPS_BINARY", "lmp"))


def lammps_available(lmp: str | None = None) -> bool:
    """True if an ``lmp`` binary is on PATH and lists the GRANULAR package."""
    exe = _lmp_binary(lmp)
    if exe is None:
        return False
    try:
        p = subprocess.run(
            [exe, "-h"], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL
        )
    except (OSError, subprocess.SubprocessError):
        return False
    return p.returncode == 0 and "GRANULAR" in p.stdout


def find_anchor_dir(anchor_dir: str | os.PathLike | None = None) -> Path:
    """Folder holding in.bench_a/in.bench_b and the data files."""
    cands = []
    if anchor_dir is not None:
        cands.append(Path(anchor_dir))
    if os.environ.get("JAXDPI_LAMMPS_ANCHORS"):
        cands.append(Path(os.environ["JAXDPI_LAMMPS_ANCHORS"]))
    repo = Path(__file__).resolve().parents[2]  # jaxdpi/io/ -> the repository
    cands += [repo.parent / "shared" / "anchors" / "lammps", Path("/work/shared/anchors/lammps")]
    for c in cands:
        if (c / "in.bench_a").is_file() and (c / "in.bench_b").is_file():
            return c
    raise FileNotFoundError(
        "LAMMPS anchor inputs not found; looked in: " + ", ".join(str(c) for c in cands)
    )


def parse_log(text: str) -> dict:
    """Read the figures of the (last) run from a LAMMPS log's text.

    Returns loop_time_s, procs, steps, atoms, particle_steps_per_s, lammps_version,
    breakdown ({section: %total}), breakdown_s ({section: avg seconds}),
    neighbor_list_builds, dangerous_builds, total_neighbors, ave_neighs_per_atom,
    mpi_tasks, omp_threads.  Missing items are None.
    """
    loops = _LOOP.findall(text)
    if not loops:
        raise LammpsError("no 'Loop time of ...' line in the LAMMPS log")
    t, procs, steps, atoms = loops[-1]
    t, procs, steps, atoms = float(t), int(procs), int(steps), int(atoms)
    tail = text[text.rfind("Loop time of") :]

    def last_num(pattern, conv=float):
        m = re.findall(pattern, tail, re.M)
        return conv(m[-1]) if m else None

    breakdown, breakdown_s = {}, {}
    for name, cols, pct in _SECTION.findall(tail):
        fields = [c.strip() for c in cols.split("|")]
        breakdown[name] = float(pct)
        # columns: min | avg | max | %varavg  ("Other" has only avg)
        nums = [f for f in fields if f]
        if nums:
            try:
                breakdown_s[name] = float(nums[1] if len(nums) >= 3 else nums[0])
            except ValueError:
                pass
    v = _VERSION.search(text)
    th = _THREADS.search(tail)
    return {
        "loop_time_s": t,
        "procs": procs,
        "steps": steps,
        "atoms": atoms,
        "particle_steps_per_s": atoms * steps / t if t > 0 else float("inf"),
        "lammps_version": v.group(1) if v else None,
        "breakdown": breakdown,
        "breakdown_s": breakdown_s,
        "neighbor_list_builds": last_num(r"^Neighbor list builds\s*=\s*(\d+)", int),
        "dangerous_builds": last_num(r"^Dangerous builds\s*=\s*(\d+)", int),
        "total_neighbors": last_num(r"^Total # of neighbors\s*=\s*(\d+)", int),
        "ave_neighs_per_atom": last_num(r"^Ave neighs/atom\s*=\s*(\S+)"),
        "mpi_tasks": int(th.group(1)) if th else None,
        "omp_threads": int(th.group(2)) if th else None,
    }


def run_lammps(
    workload: str = "b",
    nsteps: int = 2000,
    model: str | None = None,
    core: int | None = None,
    repeats: int = 3,
    *,
    nbr: str = "check",
    anchor_dir: str | os.PathLike | None = None,
    lmp: str | None = None,
    timeout: float | None = 1800.0,
    keep_dir: str | os.PathLike | None = None,
) -> dict:
    """Run an anchor workload ``repeats`` times and return the throughput figures.

    workload 'b' (agglomerates): model 'jkr' (default), 'dmt' or 'hertz'.
    workload 'a' (dense packing): model 'full' (default; also 'normal', 'ghh'),
    neighbour option ``nbr`` 'check' (default) or 'every20'.
    core: pin every run to this CPU with ``taskset -c``; None runs unpinned.

    Returns a dict with
      particle_steps_per_s_median, all (particle-steps/s of each repeat, run order),
      loop_time_s (median Loop time, s), loop_times_s (each repeat), atoms, steps,
      lammps_version, and for the run whose Loop time is the median: breakdown
      ({Pair, Neigh, Comm, Output, Modify, Other: %total}), breakdown_s,
      neighbor_list_builds, dangerous_builds, total_neighbors, ave_neighs_per_atom;
      plus workload, model, nbr, core, repeats, command.
    keep_dir: if given, the logs are copied there as ``log.<workload>.<model>.<i>``.
    """
    if workload not in WORKLOADS:
        raise ValueError(f"workload must be 'a' or 'b', got {workload!r}")
    infile, default_model, models = WORKLOADS[workload]
    model = default_model if model is None else model
    if model not in models:
        raise ValueError(f"model for workload {workload!r} must be one of {models}, got {model!r}")
    if nbr not in ("check", "every20"):
        raise ValueError(f"nbr must be 'check' or 'every20', got {nbr!r}")
    nsteps, repeats = int(nsteps), int(repeats)
    if nsteps < 1 or repeats < 1:
        raise ValueError("nsteps and repeats must be >= 1")
    exe = _lmp_binary(lmp)
    if exe is None:
        raise LammpsError("LAMMPS binary 'lmp' not found on PATH (apt-get install -y lammps)")
    src = find_anchor_dir(anchor_dir)

    cmd = [exe, "-in", infile, "-var", "model", model]
    if workload == "a":
        cmd += ["-var", "nbr", nbr]
    cmd += ["-var", "nsteps", str(nsteps), "-log", "log", "-screen", "none", "-nocite"]
    if core is not None:
        ts = shutil.which("taskset")
        if ts is None:
            raise LammpsError("taskset not found; cannot pin to a core (pass core=None)")
        cmd = [ts, "-c", str(int(core))] + cmd
    env = dict(os.environ, OMP_NUM_THREADS="1")

    runs = []
    with tempfile.TemporaryDirectory(prefix=f"lammps_{workload}_") as tmp:
        for f in src.iterdir():
            if f.is_file():
                shutil.copyfile(f, Path(tmp) / f.name)
        for i in range(repeats):
            log = Path(tmp) / "log"
            if log.exists():
                log.unlink()
            try:
                p = subprocess.run(
                    cmd,
                    cwd=tmp,
                    env=env,
                    capture_output=True,
                    text=True,
                    timeout=timeout,
                    stdin=subprocess.DEVNULL,
                )
            except subprocess.TimeoutExpired as e:
                raise LammpsError(f"LAMMPS timed out after {timeout} s: {' '.join(cmd)}") from e
            text = log.read_text(errors="replace") if log.exists() else ""
            if keep_dir is not None and text:
                Path(keep_dir).mkdir(parents=True, exist_ok=True)
                (Path(keep_dir) / f"log.{workload}.{model}.{i}").write_text(text)
            errs = [
                ln
                for ln in (text + "\n" + p.stdout + "\n" + p.stderr).splitlines()
                if ln.startswith("ERROR")
            ]
            if p.returncode != 0 or errs:
                msg = errs[0] if errs else (p.stderr.strip() or p.stdout.strip())[-500:]
                raise LammpsError(f"LAMMPS failed (rc={p.returncode}): {msg}")
            r = parse_log(text)
            if r["steps"] != nsteps:
                raise LammpsError(f"log reports {r['steps']} steps, asked for {nsteps}")
            runs.append(r)

    pps = [r["particle_steps_per_s"] for r in runs]
    times = [r["loop_time_s"] for r in runs]
    med = sorted(runs, key=lambda r: r["loop_time_s"])[(len(runs) - 1) // 2]
    return {
        "particle_steps_per_s_median": statistics.median(pps),
        "all": pps,
        "loop_time_s": statistics.median(times),
        "loop_times_s": times,
        "atoms": runs[0]["atoms"],
        "steps": runs[0]["steps"],
        "lammps_version": runs[0]["lammps_version"],
        "procs": runs[0]["procs"],
        "breakdown": med["breakdown"],
        "breakdown_s": med["breakdown_s"],
        "neighbor_list_builds": med["neighbor_list_builds"],
        "dangerous_builds": med["dangerous_builds"],
        "total_neighbors": med["total_neighbors"],
        "ave_neighs_per_atom": med["ave_neighs_per_atom"],
        "workload": workload,
        "model": model,
        "nbr": nbr if workload == "a" else None,
        "core": core,
        "repeats": repeats,
        "command": " ".join("lmp" if c == exe else c for c in cmd),
    }
