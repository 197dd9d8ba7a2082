"""Poiseuille flow in a round pipe along the lattice diagonal (flow oblique to the grid).

The aligned pipe tests (test_cfd_poiseuille*.py) have u·∇u ≡ 0 discretely and
a wall that cuts every cross-section alike; here the pipe runs along
(1, 1, 1)/√3 in a periodic cube, so the advection scheme and every wall
orientation enter. Tables: experiments/gas_diagonal_pipe.py and
GAS_VALIDATION_NOTES.md (issue 13).
"""

import pytest

from jaxdpi.cfd.validation import diagonal_pipe_case as run_case


def test_diagonal_pipe_8_cells_re_100_central_ab2_flux_within_3_percent():
    """Coarsest grid at the highest Re of the study, with the screen-haler's LES scheme
    (central + AB2, issue 13) at its advised step (0.9 ×).

    Measured: flux −2.61 %, flux-radius offset −0.026 h (14³ box, 2166 steps); van Leer +
    Euler gives −28.5 % here (GAS_VALIDATION_NOTES.md, the diagonal-pipe table).
    """
    row = run_case(8, 100.0, "central", "ab2", 0.9, log=lambda m: None)
    assert row["converged"]
    assert abs(row["flux_err"]) < 0.03, row
    assert abs(row["r_flux_offset_h"]) < 0.05, row


@pytest.mark.slow
@pytest.mark.parametrize(("advection", "time_scheme"), [("central", "ab2")])
def test_diagonal_pipe_16_cells_re_100_flux_and_dt_independence(advection, time_scheme):
    """Issue 13's target at 16 cells across, Re = 100: flux error ≤ 2 %, steady
    state independent of Δt (half step changes the flux by < 0.2 %).

    Van Leer + Euler fails it (flux −13.9 %, −28.5 % at 8 cells; GAS_VALIDATION_NOTES)."""
    row = run_case(16, 100.0, advection, time_scheme, 0.9, log=lambda m: None)
    half = run_case(16, 100.0, advection, time_scheme, 0.45, log=lambda m: None)
    assert row["converged"] and half["converged"]
    assert abs(half["flux_err"] - row["flux_err"]) < 2e-3, (row, half)
    assert abs(row["flux_err"]) < 0.02, row
