"""Smooth surrogates, the differentiable impact forward model, Hamaker fits, ``jaxdpi fit``.

Sizes are small on purpose (coarsening factor 13: 10 simulated API; 2 seeds x 1 speed;
a 2 us window): one compiled value+derivative program serves every test here, the CLI
run included (same shapes and static settings), so the file runs in about a minute on
a 2-core CPU.
"""

import json
import math
import tomllib

import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import calibrate as cal
from jaxdpi import materials as mat
from jaxdpi import metrics
from jaxdpi.cli import main as jaxdpi
from jaxdpi.dem import DEMConfig
from jaxdpi.scenarios.agglomerate import AgglomerateSpec

SPEC = AgglomerateSpec(factor=13)
SEEDS, SPEEDS = (0, 1), (1.0,)
DT, N_STEPS, WIDTH = 2e-9, 1000, 1e-7
CONFIG = DEMConfig(rolling_model="epsd2")


@pytest.fixture(scope="module")
def batch():
    pos = cal.placed_agglomerates(SPEC, SEEDS)
    return cal.impact_batch(SPEC, pos, SPEEDS, dt=DT, config=CONFIG)


# ----------------------------------------------------------------- surrogate vs count
def _random_fragments(rng, d_api, n_attached, clusters, n_far=3, overlap=1e-9):
    """A carrier at 0 with attached API, released clusters (chains of touching API) and
    far singlets; every gap is either about -overlap or > 100 nm."""
    rc, ra = 35e-6, 0.5 * d_api
    x = [np.zeros(3)]
    # attached API spread over the carrier (random sequential, no API-API contacts)
    placed = []
    while len(placed) < n_attached:
        u = rng.normal(size=3)
        p = u / np.linalg.norm(u) * (rc + ra - overlap)
        if all(np.linalg.norm(p - q) > 2 * ra + 200e-9 for q in placed):
            placed.append(p)
    x += placed
    centre = np.array([0.0, 0.0, rc + 30e-6])
    for k, size in enumerate(clusters):
        start = centre + np.array([(k + 1) * 12 * ra * 3, 0.0, 0.0])
        chain = [start]
        while len(chain) < size:
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            cand = chain[-1] + u * (2 * ra - overlap)
            gaps = [np.linalg.norm(cand - q) - 2 * ra for q in chain[:-1]]
            if all(g > 200e-9 for g in gaps):
                chain.append(cand)
        x += chain
    for k in range(n_far):
        x.append(centre + np.array([0.0, (k + 1) * 20e-6, 10e-6]))
    x = np.asarray(x)
    n = x.shape[0]
    radius = np.r_[rc, np.full(n - 1, ra)]
    species = np.r_[mat.CARRIER, np.full(n - 1, mat.API)]
    return x, radius, species


@pytest.mark.parametrize("d_api", [5e-6, 2e-6])
def test_smooth_dispersion_converges_to_the_count_as_the_width_goes_to_zero(d_api):
    rng = np.random.default_rng(7)
    errors = []
    for _ in range(4):
        # clusters on both sides of the FPF cut-off: n_max = 1 API for 5 um API, 15 for
        # 2 um (fixed sizes keep the shapes, and the compiled programs, the same)
        sizes = [1, 2, 3, 1] if d_api == 5e-6 else [15, 16, 12, 18]
        x, radius, species = _random_fragments(rng, d_api, 12, sizes)
        w = rng.integers(1, 5, size=x.shape[0]).astype(float)  # representative weights
        args = (jnp.asarray(x), jnp.asarray(radius), jnp.asarray(species), jnp.asarray(w))
        hard = metrics.dispersion(*args)
        assert 0 < float(hard.df) < 1 and float(hard.fpf) < float(hard.df)
        err = []
        for width in (3e-8, 1e-8, 1e-9, 1e-10):
            soft = metrics.smooth_dispersion(*args, width)
            err.append(max(abs(float(soft.df - hard.df)), abs(float(soft.fpf - hard.fpf))))
        errors.append(err)
    errors = np.asarray(errors)
    assert np.all(errors[:, -1] < 1e-5), errors
    assert np.all(errors[:, -1] <= errors[:, 0]), errors
    assert errors[:, 0].max() > 1e-4  # the widest width is still visibly smooth


# ----------------------------------------------------------------- forward model
def test_forward_derivative_matches_central_finite_differences(batch):
    for a in (1e-19, 2e-19):
        la = math.log(a)
        s = cal.batch_surrogate(batch, la, N_STEPS, width=WIDTH)
        assert s.members.shape == (len(SEEDS) * len(SPEEDS),)
        assert 0 < s.value < 1 and s.grad < 0  # more cohesion, fewer fines
        h = 1e-3
        up = cal.batch_surrogate(batch, la + h, N_STEPS, width=WIDTH).value
        down = cal.batch_surrogate(batch, la - h, N_STEPS, width=WIDTH).value
        fd = (up - down) / (2 * h)
        assert s.grad == pytest.approx(fd, rel=0.05), (a, s.grad, fd)
        assert np.mean(s.member_grads) == pytest.approx(s.grad, rel=1e-12)


def test_new_hamaker_and_width_do_not_recompile_but_change_the_value(batch):
    """The same batch serves new A and widths: one compiled program (its cache does not
    grow after the first call), and the values move the way the physics says."""
    a = cal.batch_surrogate(batch, math.log(1e-20), N_STEPS, width=WIDTH)
    compiled = cal._value_jvp._cache_size()
    b = cal.batch_surrogate(batch, math.log(1e-18), N_STEPS, width=WIDTH)
    c = cal.batch_surrogate(batch, math.log(1e-18), N_STEPS, width=3 * WIDTH)
    assert cal._value_jvp._cache_size() == compiled
    assert a.value > b.value  # weak cohesion releases more fines
    assert c.value != b.value


# ----------------------------------------------------------------- identifiability
@pytest.mark.parametrize("start", [10.0, 0.1])
def test_fit_recovers_a_known_hamaker_constant(batch, start):
    a_true = 2e-19
    target = cal.batch_surrogate(batch, math.log(a_true), N_STEPS, width=WIDTH).value
    res = cal.fit_hamaker(
        batch,
        target,
        N_STEPS,
        log_a0=math.log(start * a_true),
        width=WIDTH,
        max_iter=60,
        mode="forward",  # the jvp tangent through the rollout
    )
    assert res.converged, res.history
    assert res.hamaker == pytest.approx(a_true, rel=0.05), np.exp(res.history["log_a"])
    assert res.iterations == len(res.history["loss"]) >= res.evaluations
    assert res.forward_equivalents == pytest.approx(res.evaluations * cal.JVP_COST)


def test_smoothed_in_parameter_fit_recovers_it_with_forward_runs_only(batch):
    a_true = 2e-19
    target = cal.batch_surrogate(
        batch, math.log(a_true), N_STEPS, width=WIDTH, derivative=None
    ).value
    sm = cal.smoothed_surrogate(batch, math.log(a_true), N_STEPS, width=WIDTH, h=1e-3)
    ad = cal.batch_surrogate(batch, math.log(a_true), N_STEPS, width=WIDTH)
    assert sm.grad == pytest.approx(ad.grad, rel=0.05)  # small h: the tangent again
    res = cal.fit_hamaker(
        batch,
        target,
        N_STEPS,
        log_a0=math.log(10 * a_true),
        width=WIDTH,
        mode="smoothed",
        smoothing=0.05,
    )
    assert res.converged and res.hamaker == pytest.approx(a_true, rel=0.05)
    assert res.forward_equivalents == 3 * res.evaluations


def test_sign_step_halves_at_each_crossing():
    opt = cal.scale_by_sign_step(1.0)
    x = jnp.asarray(0.0)
    state = opt.init(x)
    moves = []
    for _ in range(12):  # minimise (x - 0.3)^2
        g = 2 * (x - 0.3)
        upd, state = opt.update(g, state, x)
        x = x + upd
        moves.append(float(upd))
    assert abs(float(x) - 0.3) < 0.05
    assert abs(moves[-1]) < abs(moves[0])


# ----------------------------------------------------------------- CLI
def _run(argv, capsys):
    rc = jaxdpi(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_help_and_print_config(capsys):
    with pytest.raises(SystemExit) as exc:
        jaxdpi(["fit", "--help"])
    assert exc.value.code == 0
    assert "--print-config" in capsys.readouterr().out
    rc, out, _ = _run(["fit", "--print-config"], capsys)
    assert rc == 0
    cfg = tomllib.loads(out)
    assert set(cfg) == {"agglomerate", "impact", "params", "surrogate", "fit"}
    assert cfg["surrogate"]["width"] > 0


def test_cli_bad_key_and_bad_value_exit_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[surrogate]\nwidht = 1e-7\n")
    out_dir = tmp_path / "out"
    rc, _, err = _run(["fit", "--config", str(bad), "--out", str(out_dir)], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "widht" in err and "did you mean 'width'" in err
    bad.write_text("[surrogate]\nwidth = -1e-7\n")
    rc, _, err = _run(["fit", "--config", str(bad), "--out", str(out_dir)], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "width" in err
    bad.write_text("[fit]\ntarget = 0.3\ntarget_hamaker = 1e-19\n")
    rc, _, err = _run(["fit", "--config", str(bad), "--out", str(out_dir)], capsys)
    assert rc == 2 and "not both" in err
    assert not out_dir.exists()  # checked before anything is written


def test_cli_tiny_fit_writes_its_result(tmp_path, capsys):
    cfg = tmp_path / "fit.toml"
    cfg.write_text(
        f"""[agglomerate]
factor = {SPEC.factor}
[impact]
speeds = {list(SPEEDS)}
seeds = {list(SEEDS)}
duration = {N_STEPS * DT!r}
dt = {DT!r}
rolling_model = "epsd2"
[surrogate]
width = {WIDTH!r}
[fit]
target_hamaker = 2e-19
hamaker0 = 1e-19
max_iter = 3
"""
    )
    out_dir = tmp_path / "out"
    rc, out, err = _run(["fit", "--config", str(cfg), "--out", str(out_dir)], capsys)
    assert rc == 0, err
    assert "[fit] iter" in err and "fit.json" in out
    res = json.loads((out_dir / "fit.json").read_text())
    assert res["iterations"] == len(res["history"]["loss"]) <= 3
    assert res["history"]["hamaker_J"][0] == pytest.approx(1e-19)
    assert math.isfinite(res["hamaker_J"]) and "2e-19" in res["target_source"]
    assert 0 < res["target"] < 1 and res["history"]["value"][0] != res["target"]
    assert res["config"]["surrogate"]["width"] == WIDTH
    assert tomllib.loads((out_dir / "config.toml").read_text())["fit"]["max_iter"] == 3
    assert sorted(p.name for p in out_dir.iterdir()) == ["config.toml", "fit.json"]


# ----------------------------------------------------------------- slow
@pytest.mark.slow
def test_reverse_mode_matches_forward_mode(batch):
    la = math.log(2e-19)
    fwd = cal.batch_surrogate(batch, la, N_STEPS, width=WIDTH, derivative="forward")
    rev = cal.batch_surrogate(batch, la, N_STEPS, width=WIDTH, derivative="reverse")
    assert rev.grad == pytest.approx(fwd.grad, rel=1e-8)
