"""Slow validation cases (``pytest -m slow``); the experiments record the numbers.

* Decaying isotropic turbulence (experiments/gas_decaying_turbulence.py):
  the dynamic Germano–Lilly coefficient settles at C_s ≈ 0.1–0.25 (Germano et
  al., Phys. Fluids A 3 (1991) 1760; Lilly, Phys. Fluids A 4 (1992) 633;
  Pope, *Turbulent Flows*, §13.4), and the coarse LES follows the kinetic
  energy of the fine run (restricted to the modes the coarse grid holds)
  better than the same coarse grid without a model.
* Hagen–Poiseuille refinement (experiments/gas_poiseuille.py): at 24 cells
  across both errors stay within 5 % and below the 8-cell errors (the error
  changes sign between 16 and 24 cells: recorded, not monotone), and the
  reason: the penalised wall's offset depends on ν Δt/h² (at a fixed value
  the error shrinks under refinement).
"""

import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_decaying_turbulence_dynamic_coefficient_and_energy(tmp_path):
    summary = _load("gas_decaying_turbulence").main(["--out", str(tmp_path / "dt.json")])
    assert 0.1 <= summary["cs_mean_second_half"] <= 0.25
    assert 0.1 <= summary["cs_global_second_half"] <= 0.25
    assert summary["les_rms_dev_from_fine_lowpass"] < summary["nomodel_rms_dev_from_fine_lowpass"]


@pytest.mark.slow
def test_poiseuille_refinement_to_24_cells():
    import sys

    sys.path.insert(0, str(ROOT / "tests" / "cfd"))
    from test_cfd_poiseuille import _developed_pipe

    err_uc_8, err_dp_8 = _developed_pipe(8)
    err_uc, err_dp = _developed_pipe(24)
    assert abs(err_uc) < 0.05 and abs(err_dp) < 0.05
    assert abs(err_uc) < abs(err_uc_8) and abs(err_dp) < abs(err_dp_8)


@pytest.mark.slow
def test_poiseuille_error_depends_on_nu_dt_over_h2_and_shrinks_at_fixed_value():
    """Why the error is not monotone at the default step (GAS_NOTES, Poiseuille).

    The per-step penalisation's steady state depends on ν Δt/h²; the default
    Δt (Courant-limited, ∝ h) lets that grow ∝ cells across. At 16 cells,
    halving Δt moves the effective wall inward (larger negative error); at a
    fixed ν Δt/h² = 0.032 (16 cells default, 32 cells at Δt/2) the error
    shrinks under refinement.
    """
    import sys

    sys.path.insert(0, str(ROOT / "tests" / "cfd"))
    from test_cfd_poiseuille import _developed_pipe

    _, err_dp_16 = _developed_pipe(16)
    _, err_dp_16_half = _developed_pipe(16, 0.5)
    _, err_dp_32_half = _developed_pipe(32, 0.5)
    assert err_dp_16_half < err_dp_16 < 0
    assert abs(err_dp_32_half) < 0.5 * abs(err_dp_16)
