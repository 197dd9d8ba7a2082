"""Static configuration of the gas solver (changing it recompiles).

Grid layout (marker-and-cell, uniform cubic cells of edge ``spacing``):

* cell-centred fields (pressure, ε, ν_t) have shape ``shape = (nx, ny, nz)``,
  cell ``(i, j, k)`` centred at ``origin + (i + ½, j + ½, k + ½) h``;
* velocity component ``d`` lives on the faces normal to axis ``d``: face index
  ``i`` along ``d`` sits at ``origin_d + i h``. Along a non-periodic axis both
  boundary faces are stored (``n_d + 1`` entries); along a periodic axis face
  ``n_d`` is face ``0`` and is not repeated (``n_d`` entries).

Box faces are ``"periodic"``, ``"wall"`` (no slip; carries the inlet if
``inlet`` names it) or ``"outlet"`` (zero-gradient velocity, p = 0).
"""

from __future__ import annotations

import dataclasses

BOX_FACE_KINDS = ("periodic", "wall", "outlet")
SGS_MODELS = ("none", "smagorinsky", "dynamic")
ADVECTION_SCHEMES = ("van_leer", "central")
TIME_SCHEMES = ("euler", "ab2")


@dataclasses.dataclass(frozen=True)
class GasConfig:
    """Hashable, static description of the discretisation.

    Attributes:
      shape: cells per axis ``(nx, ny, nz)``.
      spacing: cell edge h [m]; also the LES filter width Δ.
      origin: coordinates of the box's lower corner [m].
      bc: per axis ``(lower, upper)`` kinds from :data:`BOX_FACE_KINDS`.
      inlet: ``(axis, side)`` of the wall face carrying the inlet profile
        (side 0 = lower, 1 = upper), or ``None``.
      model: sub-grid model, one of :data:`SGS_MODELS`.
      variable_eps: solve the ε-weighted (variable coefficient) pressure
        equation by preconditioned CG; ``False`` uses the direct
        constant-coefficient solve, exact for ε ≡ 1.
      cg_tol, cg_maxiter: relative residual and iteration cap of that CG.
      dynamic_every: recompute the dynamic coefficient every this many steps.
      advection: ``"van_leer"`` (limited, robust, numerically dissipative:
        jax-cfd's default) or ``"central"`` (second order, kinetic-energy
        conserving, for LES validation; use with ``"ab2"``).
      time_scheme: ``"euler"`` (forward Euler, as jax-cfd) or ``"ab2"``
        (Adams–Bashforth 2 on the explicit terms; halves the diffusion limit).
      test_filter_ratio: Δ̂/Δ assumed in the dynamic model's M_ij (default 2,
        the support width of the ¼-½-¼ test filter; √6 ≈ 2.45 is the
        second-moment-equivalent width of that filter, Lund, CTR Annual
        Research Briefs 1997). Only for sensitivity studies.
      projections: penalise-and-project passes per step (≥ 1); a second pass
        removes most of the flow that the first projection pushes through the
        solid (see :func:`jaxdpi.cfd._step.step`).
    """

    shape: tuple[int, int, int]
    spacing: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bc: tuple[tuple[str, str], ...] = (("periodic", "periodic"),) * 3
    inlet: tuple[int, int] | None = None
    model: str = "dynamic"
    variable_eps: bool = False
    cg_tol: float = 1e-10
    cg_maxiter: int = 500
    dynamic_every: int = 4
    test_filter_ratio: float = 2.0
    projections: int = 2
    advection: str = "van_leer"
    time_scheme: str = "euler"

    def __post_init__(self):
        if len(self.shape) != 3 or len(self.bc) != 3:
            raise ValueError(f"shape and bc must have 3 entries, got {self.shape}, {self.bc}")
        for axis, (lo, hi) in enumerate(self.bc):
            for kind in (lo, hi):
                if kind not in BOX_FACE_KINDS:
                    raise ValueError(f"bc[{axis}]={kind!r}: allowed kinds are {BOX_FACE_KINDS}")
            if (lo == "periodic") != (hi == "periodic"):
                raise ValueError(f"bc[{axis}]: periodic must be on both sides, got {(lo, hi)}")
        if self.model not in SGS_MODELS:
            raise ValueError(f"model={self.model!r}: allowed values are {SGS_MODELS}")
        if self.inlet is not None:
            axis, side = self.inlet
            if self.bc[axis][side] != "wall":
                raise ValueError(f"inlet={self.inlet}: the inlet must sit on a 'wall' box face")
        if self.advection not in ADVECTION_SCHEMES:
            raise ValueError(f"advection={self.advection!r}: allowed {ADVECTION_SCHEMES}")
        if self.time_scheme not in TIME_SCHEMES:
            raise ValueError(f"time_scheme={self.time_scheme!r}: allowed {TIME_SCHEMES}")
        if self.projections < 1:
            raise ValueError(f"projections={self.projections}: must be >= 1")
        if not self.test_filter_ratio > 1:
            raise ValueError(f"test_filter_ratio={self.test_filter_ratio}: must be > 1")
        if self.dynamic_every < 1:
            raise ValueError(f"dynamic_every={self.dynamic_every}: must be >= 1")
        if min(self.shape) < 2:
            raise ValueError(f"shape={self.shape}: need at least 2 cells per axis")

    def periodic(self, axis: int) -> bool:
        return self.bc[axis][0] == "periodic"

    def face_shape(self, d: int) -> tuple[int, int, int]:
        """Shape of velocity component ``d`` (see module docstring)."""
        shape = list(self.shape)
        shape[d] += 0 if self.periodic(d) else 1
        return tuple(shape)

    @property
    def has_outlet(self) -> bool:
        return any("outlet" in sides for sides in self.bc)
