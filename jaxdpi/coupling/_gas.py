"""Gas parameters prepared for coupling."""

from __future__ import annotations

import dataclasses

from jaxdpi import cfd


def with_variable_eps(gas_params: cfd.GasParams) -> cfd.GasParams:
    """The same gas with the ε-weighted (variable-coefficient) pressure solve switched on.

    The coupled step needs it: ε varies where particles are, and the implicit drag
    enters the pressure equation as a face weight (:func:`jaxdpi.cfd._pressure.project`).
    """
    if gas_params.config.variable_eps:
        return gas_params
    config = dataclasses.replace(gas_params.config, variable_eps=True)
    return dataclasses.replace(gas_params, config=config)
