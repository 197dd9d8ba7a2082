"""Host-side construction of gas parameters, with the input checks.

Every refusal names the offending parameter and the allowed or safe value.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import scipy.ndimage

from jaxdpi.cfd import _geometry as geo
from jaxdpi.cfd import _stability
from jaxdpi.cfd._config import GasConfig
from jaxdpi.cfd._step import GasParams

AIR_RHO = 1.2  # kg/m³, air at 20 °C
AIR_NU = 1.5e-5  # m²/s
CFL_MAX = 0.5  # Courant number on the peak *inlet* speed behind the screen-haler's default Δt
DIFFUSION_MAX = 1.0 / 6.0  # ν Δt / h² bound of explicit 3-D diffusion (forward Euler)
# Peak speed / inlet speed the screen-haler's default step is designed for, per
# advection scheme. Van Leer: jets reach 1.8–1.9 × the inlet speed (0.2 and 0.5 mm
# runs, GAS_NOTES.md: max|u| 54–57 m/s at 30 m/s inlet). Central (not dissipative,
# resolves more of the turbulence): 2.1–2.3 × at 0.5 mm (max|u| 65–70 m/s at 30.3 m/s,
# experiments/gas_les_scheme.py, GAS_VALIDATION_NOTES.md), so 2.5 keeps a margin.
JET_SPEED_FACTOR = {"van_leer": 2.0, "central": 2.5}
# Smallest inlet speed [m/s] a screen-haler time step is designed for (see screen_haler).
MIN_DESIGN_SPEED = 1.0
MIN_CELLS_ACROSS = 8
LPM = 1e-3 / 60.0  # m³/s per L/min
# Penalisation time of partly solid faces, τ_w = min(a h²/ν, b h/U) (see
# wall_time). a: the value for which the linear-ramp indicator's wall offset,
# averaged over where a round pipe's wall cuts the grid, is zero in the steady
# 2-D model of experiments/gas_penalisation_model.py (results/
# gas_penalisation_model.log: +0.001 h at 16 cells, −0.0003 h at 32; 0.02 gives
# −0.030 h, 0.04 gives +0.027 h). b: 0.9 × the Courant limit, so that
# where advection is the faster refill τ_w equals the default Δt and the
# screen-haler keeps the behaviour its leak and flux figures were measured with
# (not calibrated).
WALL_VISCOUS_NUMBER = 0.03
WALL_COURANT_NUMBER = 0.9 * CFL_MAX


def safe_time_step(
    spacing, peak_speed, nu, nu_t_max=0.0, *, advection="van_leer", time_scheme="euler"
):
    """Largest stable Δt [s] of the configured scheme (combined condition).

    Advection and diffusion limit Δt *together*, not separately: forward Euler
    with the van Leer (upwind-limited) fluxes needs Σ_d |u_d| Δt/h + 6 ν Δt/h²
    ≤ 1, central advection with Euler needs ν Δt/h² ≤ 1/6 and |u|² Δt ≤ 2ν,
    and Adams–Bashforth 2 is bounded by a von Neumann scan (about half the
    Euler step; see :mod:`jaxdpi.cfd._stability` for the derivations).

    Args:
      spacing: h [m].
      peak_speed: the largest velocity the flow reaches [m/s]: a number (flow
        along a grid axis) or its 3 component magnitudes (|u_x|, |u_y|,
        |u_z|); for a speed U in an unknown direction pass (U, U, U)/√3.
      nu: kinematic viscosity [m²/s]; nu_t_max: largest sub-grid viscosity
        [m²/s] (the step is safe for every ν_eff between ν and ν + ν_t,max).
      advection: ``"van_leer"`` or ``"central"``; time_scheme: ``"euler"`` or
        ``"ab2"`` (as :class:`GasConfig`).
    Returns:
      Δt [s]; ``inf`` for a fluid at rest without viscosity.
    """
    return float(
        _stability.stable_time_step(spacing, peak_speed, nu, nu_t_max, advection, time_scheme)
    )


def wall_time(spacing, nu, reference_speed=0.0):
    """Penalisation time τ_w [s] of partly solid faces, independent of Δt.

    A partly solid face relaxes towards rest at χ / ((1 − χ) τ_w) while the
    flow refills it, by viscosity at ~ν/h² and by advection at ~U/h. The wall
    lands on the indicator's χ = ½ contour when τ_w is a fixed fraction of the
    faster of the two refill times: ``τ_w = min(a h²/ν, b h/U)`` with
    ``a = WALL_VISCOUS_NUMBER`` and ``b = WALL_COURANT_NUMBER``. In resolved
    laminar flow the viscous time wins (cell Reynolds number U h/ν below
    b/a = 15), the offset is a fixed fraction of h and errors shrink ∝ h.

    U is the speed *next to the wall*: in a resolved laminar wall layer that
    is ~ shear · h, small, so the validation pipes pass 0 (viscous time only);
    in the screen-haler the wall layer is not resolved (h⁺ ≈ 24 at 0.2 mm)
    and the first gas cells move at a good fraction of the inlet speed, so it
    passes the peak inlet speed, and τ_w equals van Leer + Euler's default
    Δt there (U h/ν ≈ 400 at 0.2 mm); the default central + AB2 step is about
    9× shorter, so τ_w spans several steps.

    Args:
      spacing: h [m]; nu: kinematic viscosity [m²/s];
      reference_speed: U [m/s], the near-wall velocity scale; 0 → viscous
        time only.
    """
    tau = WALL_VISCOUS_NUMBER * spacing**2 / nu
    if reference_speed > 0:
        tau = min(tau, WALL_COURANT_NUMBER * spacing / reference_speed)
    return float(tau)


def check_time_step(
    dt, spacing, peak_speed, nu, nu_t_max=0.0, *, advection="van_leer", time_scheme="euler"
):
    """Refuse a Δt above :func:`safe_time_step` of the configured scheme, quoting it.

    Arguments as :func:`safe_time_step`. The message names the dominant part:
    "CFL limit" where the advective Courant sum is the larger part of the
    combined condition, "diffusion limit" where ν Δt/h² is.
    """
    safe = safe_time_step(
        spacing, peak_speed, nu, nu_t_max, advection=advection, time_scheme=time_scheme
    )
    if dt <= safe * (1 + 1e-12):
        return
    speeds = np.abs(np.asarray(peak_speed, dtype=float))
    courant = float(speeds.sum()) * dt / spacing
    nu_eff = nu + nu_t_max
    diff = nu_eff * dt / spacing**2
    kind = "CFL" if courant >= 6 * diff else "diffusion"
    raise ValueError(
        f"dt={dt:.4g} s violates the {kind} limit of {advection} advection with {time_scheme} "
        f"time stepping for spacing={spacing:.4g} m, peak speed {peak_speed} m/s and "
        f"viscosity {nu_eff:.4g} m²/s (Courant sum {courant:.3g}, ν dt/h² = {diff:.3g}, "
        f"dt / safe = {dt / safe:.3g} > 1); use dt <= {safe:.4g} s"
    )


def check_positive(name, value):
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name}={value!r} must be a positive number")


def check_resolution(spacing, diameter):
    cells = diameter / spacing
    if cells < MIN_CELLS_ACROSS:
        raise ValueError(
            f"spacing={spacing:.4g} m puts only {cells:.3g} cells across the "
            f"{diameter * 1e3:.3g} mm tube; at least {MIN_CELLS_ACROSS} are needed: use "
            f"spacing <= {diameter / MIN_CELLS_ACROSS:.4g} m"
        )


def check_flow_path(config: GasConfig, chi_c, inlet_open):
    """Refuse a geometry in which no gas path joins the inlet to the outlet."""
    fluid = chi_c < 0.5
    labels, _ = scipy.ndimage.label(fluid)
    axis, side = config.inlet
    inlet_cells = np.take(labels, 0 if side == 0 else -1, axis=axis)[
        np.squeeze(inlet_open, axis) > 0.5
    ]
    out_ids = set()
    for d, sides in enumerate(config.bc):
        for s, kind in enumerate(sides):
            if kind == "outlet":
                out_ids |= set(np.unique(np.take(labels, 0 if s == 0 else -1, axis=d)))
    out_ids.discard(0)
    in_ids = set(np.unique(inlet_cells)) - {0}
    if not in_ids:
        raise ValueError("geometry: the inlet face has no open gas cell")
    if not in_ids & out_ids:
        raise ValueError(
            "geometry: the flow path is blocked — no gas cell connects the inlet to the "
            "outlet; remove the obstruction (e.g. plug_x=None)"
        )


def _params(config, chi, chi_c, profile, *, rho, nu, dt, rate, peak, cs, wall_speed=0.0):
    """GasParams with the derived penalisation times.

    η = 1e-6 Δt (fully solid faces keep 1e-6 of their velocity per step) and
    τ_w = :func:`wall_time` of the grid spacing, ν and ``wall_speed`` [m/s]
    (the near-wall velocity scale; 0 → viscous time only). Without solid
    (χ ≡ 0) neither matters: the penalisation coefficient is exactly 0.
    """
    f = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    return GasParams(
        config=config,
        rho=f(rho),
        nu=f(nu),
        dt=f(dt),
        eta=f(1e-6 * dt),
        wall_time=f(wall_time(config.spacing, nu, wall_speed)),
        inlet_rate=f(rate),
        inlet_peak=f(peak),
        cs=f(cs),
        chi=tuple(f(c) for c in chi),
        chi_c=f(chi_c),
        inlet_profile=f(profile),
    )


def screen_haler(
    spacing=0.2e-3,
    *,
    peak_flow_lpm=None,
    ramp_rate=None,
    t_ramp=0.2,
    dt=None,
    model="dynamic",
    geometry: geo.ScreenHaler | None = None,
    rho=AIR_RHO,
    nu=AIR_NU,
    cs=0.17,
    variable_eps=False,
    until=None,
    advection="central",
    time_scheme="ab2",
):
    """Parameters for the screen-haler (docs/physics.md §6).

    Args:
      spacing: cell edge h [m] (paper: 0.2e-3); at least 8 cells across the tube.
      peak_flow_lpm: plateau flow [L/min] (paper: 70, 40), reached at
        ``t_ramp`` [s] unless ``ramp_rate`` is given. Default 70.
      ramp_rate: inlet acceleration [m/s²] (paper: 150, 75); the plateau is
        then ``peak_flow_lpm`` (default 70 L/min).
      dt: time step [s]; ``None`` picks 0.9 × :func:`safe_time_step` of the
        scheme for a peak speed of :data:`JET_SPEED_FACTOR` × the inlet speed.
      model: ``"dynamic"``, ``"smagorinsky"`` or ``"none"``.
      geometry: a :class:`ScreenHaler` (default: the paper's).
      rho, nu: gas density [kg/m³] and kinematic viscosity [m²/s] (air).
      cs: Smagorinsky constant; variable_eps: ε-weighted pressure solve.
      advection, time_scheme: the discretisation, as :class:`GasConfig`
        (``"central"``/``"van_leer"``, ``"ab2"``/``"euler"``); the default Δt
        follows the scheme's own stability condition. The default, central +
        AB2, is the LES scheme chosen from measurements (issue 13,
        experiments/GAS_VALIDATION_NOTES.md): van Leer's limiter removed 3.9 ×
        the sub-grid model's dissipation from the screen-haler's flow at 0.5 mm,
        lost 14 % of the flux of a laminar Re = 100 pipe along the grid's
        diagonal (central: 1.8 %), and put the coarse decaying-turbulence runs
        further from the resolved reference. It costs a 9× shorter step on
        the 70 L/min plateau at 0.5 mm (8.26e-7 against 7.44e-6 s, each
        scheme at its own design peak, 2.5× and 2.0× the inlet speed).
      until: time [s] the run ends at, or ``None``. A run that stops during the
        ramp never sees the plateau speed: the time step is then set, and
        checked, for the largest inlet speed it reaches, min(rate · until,
        plateau) (a coupled run to 0.07 s at the paper's ramp reaches 35 % of
        the plateau, so its step is ≈ 2.9× longer), but never for less than
        ``MIN_DESIGN_SPEED`` (1 m/s; or the plateau if lower).
    Returns:
      :class:`GasParams`; the inlet speed is the plateau flow divided by the
      open area of the discrete inlet disk, so the inlet flux is exact.
    Raises:
      ValueError naming the parameter and the allowed/safe value (flow rate
      ≤ 0, fewer than 8 cells across, blocked flow path, CFL/diffusion).

    Near-wall resolution: at 70 L/min (Re ≈ 14 000) Blasius' friction factor
    gives u_τ ≈ 1.8 m/s, so one cell is h⁺ ≈ 24 at 0.2 mm and ≈ 61 at 0.5 mm:
    the viscous sublayer is not resolved and there is no wall model; the
    resolved viscous wall shear is well below the Blasius value (measured
    ≈ 5× lower at 0.5 mm, see experiments/gas_screen_haler.py and
    experiments/GAS_NOTES.md).
    """
    geom = geometry or geo.ScreenHaler()
    check_positive("spacing", spacing)
    check_resolution(spacing, geom.diameter)
    if peak_flow_lpm is None and ramp_rate is None:
        peak_flow_lpm = 70.0
    if peak_flow_lpm is not None:
        check_positive("peak_flow_lpm", peak_flow_lpm)
    if ramp_rate is not None:
        check_positive("ramp_rate", ramp_rate)
    check_positive("t_ramp", t_ramp)
    shape, origin = geom.box(spacing)
    bc = (("outlet", "wall"), ("wall", "wall"), ("wall", "wall"))
    config = GasConfig(
        shape=shape,
        spacing=spacing,
        origin=tuple(float(o) for o in origin),
        bc=bc,
        inlet=(2, 1),
        model=model,
        variable_eps=variable_eps,
        advection=advection,
        time_scheme=time_scheme,
    )
    chi, chi_c = geo.indicators(config, geom.sdf)
    profile = geo.inlet_profile(config, geom.sdf)
    check_flow_path(config, chi_c, profile)
    open_area = float(profile.sum()) * spacing**2
    q_peak = (peak_flow_lpm if peak_flow_lpm is not None else 70.0) * LPM
    peak = q_peak / open_area
    rate = ramp_rate if ramp_rate is not None else peak / t_ramp
    if until is not None:
        check_positive("until", until)
    reached = peak if until is None else min(peak, rate * until)
    # A very short run reaches almost no inlet speed, and its step would then be set by
    # diffusion alone (~2 ms at 0.5 mm); but settling particles and the start-up
    # transient move the gas at ~0.1-1 m/s regardless (measured: Courant 1.38 at
    # 0.33 m/s with a 2.1 ms step in a 0.1 ms coupled run). Design for >= 1 m/s.
    reached = max(reached, min(peak, MIN_DESIGN_SPEED))
    jet = JET_SPEED_FACTOR[advection] * reached
    if dt is None:
        dt = 0.9 * safe_time_step(
            spacing, jet, nu, advection=config.advection, time_scheme=config.time_scheme
        )
    check_positive("dt", dt)
    check_time_step(
        dt, spacing, jet, nu, advection=config.advection, time_scheme=config.time_scheme
    )
    return _params(
        config,
        chi,
        chi_c,
        profile,
        rho=rho,
        nu=nu,
        dt=dt,
        rate=rate,
        peak=peak,
        cs=cs,
        wall_speed=peak,
    )


def periodic_pipe(
    diameter,
    cells_across,
    length_cells=4,
    *,
    nu,
    rho=1.0,
    dt,
    model="none",
    margin_cells=2,
    reference_speed=0.0,
):
    """A straight round pipe along a periodic x, walls on the y and z box faces.

    ``reference_speed`` [m/s] is the flow's velocity scale for the wall
    penalisation time (:func:`wall_time`); the default 0 uses the viscous
    time only, right for the laminar body-force-driven validation.
    """
    check_positive("diameter", diameter)
    h = diameter / cells_across
    check_resolution(h, diameter)
    n = int(cells_across + 2 * margin_cells)
    shape = (int(length_cells), n, n)
    origin = (0.0, -0.5 * n * h, -0.5 * n * h)
    bc = (("periodic", "periodic"), ("wall", "wall"), ("wall", "wall"))
    config = GasConfig(shape=shape, spacing=h, origin=origin, bc=bc, model=model)
    sdf = geo.pipe_sdf(0.5 * diameter, 0.0, 0.0)
    chi, chi_c = geo.indicators(config, sdf)
    check_time_step(dt, h, 0.0, nu, advection=config.advection, time_scheme=config.time_scheme)
    return _params(
        config,
        chi,
        chi_c,
        np.zeros((1, 1, 1)),
        rho=rho,
        nu=nu,
        dt=dt,
        rate=0.0,
        peak=0.0,
        cs=0.17,
        wall_speed=reference_speed,
    )


def diagonal_pipe(
    diameter,
    cells_across,
    *,
    nu,
    peak_speed,
    rho=1.0,
    dt=None,
    advection="van_leer",
    time_scheme="euler",
    wall_cells=1.5,
):
    """A round pipe along the lattice diagonal (1, 1, 1)/√3 in a periodic cube.

    No box walls: the pipe's periodic images are separated by at least
    ``2 wall_cells`` cells of penalised solid (the axis images are N h √(2/3)
    apart in an N³ cube, so N = ⌈(cells_across + 2 wall_cells)/√(2/3)⌉). The
    wall cuts the grid at every orientation, and the developed flow crosses
    every grid line at the same angle (|u_d| = |u|/√3), so the advection term,
    which vanishes identically in the aligned pipe, is exercised.

    Args:
      diameter: D [m]; cells_across: D/h (≥ 8); nu, rho: as elsewhere;
      peak_speed: the centreline speed [m/s] the Δt is advised on;
      dt: step [s] (``None``: 0.9 × :func:`safe_time_step` for that speed
        along the diagonal); advection, time_scheme: as :class:`GasConfig`.
    """
    check_positive("diameter", diameter)
    h = diameter / cells_across
    check_resolution(h, diameter)
    n = int(np.ceil((cells_across + 2 * wall_cells) / np.sqrt(2.0 / 3.0)))
    config = GasConfig(
        shape=(n, n, n), spacing=h, model="none", advection=advection, time_scheme=time_scheme
    )
    sdf = geo.diagonal_pipe_sdf(0.5 * diameter, n * h, (0.5 * n * h,) * 3)
    chi, chi_c = geo.indicators(config, sdf)
    speed = np.full(3, peak_speed / np.sqrt(3.0))
    kw = {"advection": advection, "time_scheme": time_scheme}
    if dt is None:
        dt = 0.9 * safe_time_step(h, speed, nu, **kw)
    check_positive("dt", dt)
    check_time_step(dt, h, speed, nu, **kw)
    return _params(
        config,
        chi,
        chi_c,
        np.zeros((1, 1, 1)),
        rho=rho,
        nu=nu,
        dt=dt,
        rate=0.0,
        peak=0.0,
        cs=0.17,
    )


def straight_pipe(
    cells_across,
    *,
    geometry: geo.StraightPipe | None = None,
    mean_speed=1.0,
    nu=0.01,
    rho=1.0,
    dt=None,
    t_ramp=None,
    model="none",
    margin_cells=2,
    reference_speed=0.0,
):
    """A straight round pipe with a uniform-velocity inlet and a pressure outlet.

    Uses the screen-haler's boundary machinery: the inlet is the open part of
    the ``x = 0`` wall box face (speed ``mean_speed`` scaled so that the
    discrete inlet flux is exactly ``mean_speed · π D²/4``), the outlet is the
    ``x = length`` box face (zero-gradient velocity, p = 0), and the pipe wall
    is the penalised indicator of :class:`~jaxdpi.cfd._geometry.StraightPipe`
    with ``margin_cells`` of solid to the wall box faces.

    Args:
      cells_across: pipe diameter in cells (≥ 8); the spacing is D / cells_across.
      geometry: a :class:`StraightPipe` (default D = 1 m, length 10 m).
      mean_speed: bulk speed U = Q / (π D²/4) [m/s]; Re = U D / ν.
      nu, rho: kinematic viscosity [m²/s] and density [kg/m³].
      dt: time step [s]; ``None`` picks Courant 0.4 on the laminar centreline
        speed 2U, capped by ν Δt/h² ≤ 0.15.
      t_ramp: inlet ramp time [s] from rest (``None``: 10 steps).
      model: sub-grid model (``"none"`` for laminar validation).
      reference_speed: near-wall velocity scale [m/s] for the wall
        penalisation time (:func:`wall_time`); 0 (default) uses the viscous
        time only, right for a resolved laminar wall layer.
    Returns:
      :class:`GasParams`; ``inlet_peak`` is the inlet face speed [m/s].
    Raises:
      ValueError naming the parameter (fewer than 8 cells across, Δt over the
      CFL or diffusion limit, non-positive speed).
    """
    geom = geometry or geo.StraightPipe()
    check_positive("mean_speed", mean_speed)
    check_positive("cells_across", cells_across)
    h = geom.diameter / cells_across
    check_resolution(h, geom.diameter)
    shape, origin = geom.box(h, margin_cells)
    bc = (("wall", "outlet"), ("wall", "wall"), ("wall", "wall"))
    config = GasConfig(shape=shape, spacing=h, origin=origin, bc=bc, inlet=(0, 0), model=model)
    chi, chi_c = geo.indicators(config, geom.sdf)
    profile = geo.inlet_profile(config, geom.sdf)
    check_flow_path(config, chi_c, profile)
    q = mean_speed * np.pi * geom.diameter**2 / 4
    peak = q / (float(profile.sum()) * h * h)
    if dt is None:
        dt = min(0.4 * h / (2 * mean_speed), 0.15 * h * h / nu)
    check_positive("dt", dt)
    check_time_step(
        dt,
        h,
        max(peak, 2 * mean_speed),
        nu,
        advection=config.advection,
        time_scheme=config.time_scheme,
    )
    if t_ramp is None:
        t_ramp = 10 * dt
    check_positive("t_ramp", t_ramp)
    return _params(
        config,
        chi,
        chi_c,
        profile,
        rho=rho,
        nu=nu,
        dt=dt,
        rate=peak / t_ramp,
        peak=peak,
        cs=0.17,
        wall_speed=reference_speed,
    )


def periodic_box(
    shape,
    spacing,
    *,
    nu,
    dt,
    rho=1.0,
    model="none",
    cs=0.17,
    variable_eps=False,
    advection="van_leer",
    time_scheme="euler",
):
    """A fully periodic box without solids (Taylor–Green, decaying turbulence)."""
    config = GasConfig(
        shape=tuple(shape),
        spacing=spacing,
        model=model,
        variable_eps=variable_eps,
        advection=advection,
        time_scheme=time_scheme,
    )
    chi = tuple(np.zeros(config.face_shape(d)) for d in range(3))
    return _params(
        config,
        chi,
        np.zeros(config.shape),
        np.zeros((1, 1, 1)),
        rho=rho,
        nu=nu,
        dt=dt,
        rate=0.0,
        peak=0.0,
        cs=cs,
    )


def vertical_column(
    width,
    height,
    spacing,
    *,
    superficial_speed,
    ramp_rate=None,
    nu,
    rho=1.0,
    dt,
    model="none",
    variable_eps=True,
):
    """A vertical square column: uniform-velocity inlet at the bottom, outlet on top.

    The box ``[0, width]² × [0, height]`` (gravity is the caller's, −z for a bed):
    its four side faces are no-slip ``"wall"`` box faces, the bottom face ``z = 0``
    is a wall carrying a uniform inlet over its whole area (so the superficial
    velocity is exactly the inlet speed) and the top face ``z = height`` is the
    pressure outlet (p = 0, zero-gradient velocity). There is no penalised solid
    (χ ≡ 0): the column's walls are the box faces. Made for packed and fluidised
    beds (CFDEMcoupling's ErgunTestMPI, experiments/ergun_bed.py).

    Args:
      width, height: column cross-section edge and height [m]; each a whole number
        of cells of edge ``spacing`` [m] (within 1e-9 of one), at least 2 cells.
      superficial_speed: inlet plateau speed U [m/s] (``inlet_peak``).
      ramp_rate: inlet acceleration [m/s²]; the inlet speed is
        ``min(ramp_rate · t, U)`` (start a ramp at U₀ by starting the gas state at
        t₀ = U₀ / ramp_rate). ``None``: a step to U (ramp over one Δt).
      nu, rho: gas kinematic viscosity [m²/s] and density [kg/m³].
      dt: time step [s], checked against :func:`check_time_step` at speed U.
      model: sub-grid model (``"none"``: laminar, right for a bed at Re_p ~ 1).
      variable_eps: ε-weighted pressure solve (needed by the coupling; default on).
    Returns:
      :class:`GasParams`.
    Raises:
      ValueError naming the parameter (non-positive or non-whole-cell sizes, Δt over
      the limit).
    """
    for name, value in (("width", width), ("height", height), ("spacing", spacing)):
        check_positive(name, value)
    check_positive("superficial_speed", superficial_speed)
    cells = []
    for name, value in (("width", width), ("height", height)):
        n = value / spacing
        if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 2:
            raise ValueError(
                f"{name}={value:.6g} m must be a whole number (>= 2) of cells of "
                f"spacing={spacing:.6g} m, got {n:.6g} cells"
            )
        cells.append(int(round(n)))
    nxy, nz = cells
    check_positive("dt", dt)
    bc = (("wall", "wall"), ("wall", "wall"), ("wall", "outlet"))
    config = GasConfig(
        shape=(nxy, nxy, nz),
        spacing=float(spacing),
        bc=bc,
        inlet=(2, 0),
        model=model,
        variable_eps=variable_eps,
    )
    check_time_step(
        dt,
        spacing,
        superficial_speed,
        nu,
        advection=config.advection,
        time_scheme=config.time_scheme,
    )
    if ramp_rate is None:
        ramp_rate = superficial_speed / dt
    check_positive("ramp_rate", ramp_rate)
    chi = tuple(np.zeros(config.face_shape(d)) for d in range(3))
    return _params(
        config,
        chi,
        np.zeros(config.shape),
        np.ones((nxy, nxy, 1)),
        rho=rho,
        nu=nu,
        dt=dt,
        rate=ramp_rate,
        peak=superficial_speed,
        cs=0.17,
    )
