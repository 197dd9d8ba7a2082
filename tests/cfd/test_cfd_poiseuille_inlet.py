"""Hagen–Poiseuille flow behind a uniform inlet (:func:`jaxdpi.cfd.validation.inlet_pipe`;
table: experiments/gas_poiseuille_inlet.py).

Straight penalised round pipe at Re = 100 with the screen-haler's inlet
(uniform speed on the open part of a wall box face) and outlet (zero-gradient
velocity, p = 0). Reference: the Hagen–Poiseuille solution for the imposed
flux (White, *Viscous Fluid Flow*, 3rd ed., §3-3.3): u_c = 2U,
−dp/dx = 32 μ U / D², compared in the developed part of the pipe (entrance
length ≈ 0.06 Re D = 6 D).
"""

import numpy as np
import pytest

from jaxdpi import cfd
from jaxdpi.cfd.validation import inlet_pipe


def test_inlet_pipe_coarsest_grid_conserves_flux_and_approaches_poiseuille():
    """8 cells across (the coarsest allowed), 10 D pipe, window 7–9 D, t = 10 D/U.

    A check of the inlet/outlet machinery on a short, coarse pipe. Measured
    on this set-up with the fixed wall time (GAS_VALIDATION_NOTES.md §B):
    centreline −3.2 % (four faces at r = h/√2, which read 3.1 % low on a
    parabola), −0.05 % (fit), −dp/dx +2.4 %; with the former Δt-based wall
    time −dp/dx was +12.6 % (wall 0.12 h inside), hence the former 15 %
    bound, now the issue's 5 %. The default resolution (16 cells) is the
    slow test below.
    """
    res = inlet_pipe(8, t_end=10.0, length=10.0, window=(7.0, 9.0), log=None)
    np.testing.assert_allclose(res["q_in"], res["q_imposed"], rtol=1e-12)
    assert abs(res["q_out_gas"] / res["q_in"] - 1) < 0.01
    assert res["last_chunk_change_centreline"] < 1e-6
    assert res["last_chunk_change_dpdx"] < 1e-6
    assert abs(res["centreline_error"]) < 0.05, res["centreline_error"]
    assert abs(res["dpdx_error"]) < 0.05, res["dpdx_error"]


def test_straight_pipe_refuses_too_few_cells_across():
    with pytest.raises(ValueError, match="at least 8 are needed"):
        cfd.straight_pipe(6)


@pytest.mark.slow
def test_inlet_pipe_within_5_percent_at_16_cells_and_better_than_8():
    """Default set-up (15 D pipe, window 10–14 D, t = 20 D/U) at 8 and 16 cells across.

    Both centreline estimates (four faces around the axis; r = 0 value of a
    parabolic fit) and −dp/dx within 5 % of Hagen–Poiseuille at 16 cells, and
    each error smaller than at 8 cells.
    """
    coarse = inlet_pipe(8, log=None)
    fine = inlet_pipe(16, log=None)
    for key in ("centreline_error", "centreline_fit_error", "dpdx_error"):
        assert abs(fine[key]) < 0.05, (key, fine[key])
        assert abs(fine[key]) < abs(coarse[key]), (key, fine[key], coarse[key])
