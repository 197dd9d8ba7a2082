"""Slow validation cases (``pytest -m slow``); the experiments record the numbers.

* Decaying isotropic turbulence (:mod:`jaxdpi.cfd.turbulence`; table:
  experiments/gas_decaying_turbulence.py):
  the dynamic Germano–Lilly coefficient settles at C_s ≈ 0.1–0.25 (Germano et
  al., Phys. Fluids A 3 (1991) 1760; Lilly, Phys. Fluids A 4 (1992) 633;
  Pope, *Turbulent Flows*, §13.4), and the coarse LES follows the kinetic
  energy of the fine run (restricted to the modes the coarse grid holds)
  better than the same coarse grid without a model.
* Hagen–Poiseuille refinement (:func:`jaxdpi.cfd.validation.periodic_pipe_errors`;
  table: experiments/gas_poiseuille.py): both errors
  shrink at every doubling of the grid, 8 → 16 → 32 cells across, at the
  default (Courant-limited) step. The wall offset is a fixed fraction of a
  cell on average but depends on where the circle cuts the grid (±0.04 h,
  experiments/gas_penalisation_model.py), so sequences that are not
  self-similar (16 → 20) need not be monotone; doubling is.
"""

import pytest


@pytest.mark.slow
def test_decaying_turbulence_dynamic_coefficient_and_energy():
    """The experiment's default case: 64³ reference, 16³ LES and no-model runs, ν = 0.01,
    t = 2, k0 = 3 (central + AB2 throughout)."""
    from jaxdpi.cfd import turbulence as tu

    coeff = tu.random_modes(64, k0=3.0)
    runs = {
        "les": tu.simulate(16, "dynamic", coeff, 0.01, 2.0),
        "nomodel": tu.simulate(16, "none", coeff, 0.01, 2.0),
        "fine": tu.simulate(64, "none", coeff, 0.01, 2.0, n_coarse=16, lowpass_sizes=(16,)),
    }
    summary = tu.decay_summary(runs)
    assert 0.1 <= summary["cs_mean_second_half"] <= 0.25
    assert 0.1 <= summary["cs_global_second_half"] <= 0.25
    assert summary["les_rms_dev_from_fine_lowpass"] < summary["nomodel_rms_dev_from_fine_lowpass"]


@pytest.mark.slow
def test_poiseuille_errors_shrink_at_each_grid_doubling():
    from jaxdpi.cfd.validation import periodic_pipe_errors

    errors = [periodic_pipe_errors(n) for n in (8, 16, 32)]
    for coarse, fine in zip(errors, errors[1:]):
        assert abs(fine[0]) < abs(coarse[0]), errors  # centreline
        assert abs(fine[1]) < abs(coarse[1]), errors  # pressure drop
    assert max(abs(e) for e in errors[1]) < 0.05
