"""Single-stage unguided rockets: a solid motor, per-surface aerodynamics, a rail launch.

Body reference coordinates: x along the axis towards the nose [m] from any fixed origin
(RocketPy's "tail_to_nose" rocket coordinates can be used as they are); the CG is on the axis.

Mass properties at the current mass m (the state), with m_p = m - m_dry the propellant left,
from three parts: the rocket without its motor (m_r at x_r, J_r), the motor case (m_c at x_c,
J_c) and the propellant (m_p at x_p, J_p0 m_p / m_p0), each J = (axial, lateral, lateral)
about the part's own CG:

    x_cg = sum_k m_k x_k / m,   J_xx = sum_k J_k,ax,
    J_yy = J_zz = sum_k J_k,lat + m_k (x_k - x_cg)^2

Loads in free flight, body axes, about the CG:

    thrust  T(t) along +x, on the axis; m_dot = -T / c (`motor.SolidMotor`)
    drag    -qbar S C_D(Mach) along x, C_D the power-on curve while the motor burns (t < t_b)
            and the power-off curve after
    lift    for each surface i (nose, fins, tail) at its centre of pressure x_i, in the air
            flow it sees, v_i = v_air_b + w_rel x r_i (r_i from the CG to x_i, w_rel the rate
            relative to the air): qbar_i S CN_alpha_i(Mach) alpha_i opposite v_i's lateral part,
            alpha_i the angle between v_i and the axis, qbar_i = rho |v_i|^2 / 2. The w_rel x r_i
            terms are the pitch and yaw damping; CN_alpha_i at the CG's Mach.
    jet     M = m_dot S w_rel, S = diag(r_N^2/2, r_N^2/4 + l^2, r_N^2/4 + l^2) (l: CG to
            nozzle exit), the jet damping of RocketPy's equations of motion: the exhaust
            leaves the nozzle disc with the lateral speed w l of its exit plane

This is RocketPy's model (Barrowman surfaces, axial drag) up to the reference point of the
equations (launchjax integrates the CG, RocketPy the centre of dry mass).

Flight sequence (phases), after RocketPy's rail launch:

    0  on the rail, held (moving with the Earth) until the thrust exceeds the component of
       the weight along the rail (as RocketPy: no sliding back)         -> event "liftoff"
    1  on the rail, d its direction: the rocket slides along it without rotating relative to
       the Earth. The rail's reaction force and moment are part of the loads:
           s''  = d . (F/m + g - w_E x (w_E x r))                  along-rail acceleration
           a_i  = s'' d + 2 w_E x v_rel + w_E x (w_E x r),   F_b = m C_bi (a_i - g)
           M_b  = J w_req' + w x (J w) + J_dot w,   w_req' = -w x (C_bi w_E)
       until the CG has travelled the rail's usable length (the forward rail button leaves
       the rail; RocketPy's `effective_1rl`)                              -> event "rail_exit"
    2  free flight under thrust, until burnout at t_b (a time event)     -> event "burnout"
    3  coasting: no thrust, power-off drag. A motor that burns out on the rail leaves it
       unpowered: phase 2 is skipped, and "burnout" is recorded at the rail exit.

Not modelled: a rocket that stops on the rail (its motor too weak, or burnt out before the
exit) slides back down the rail's line past its foot (the along-rail acceleration is not
bounded at the start of the rail), until the ground impact.

Burnout, where the drag changes curves (and a curve that does not end at 0 thrust stops), is
a phase boundary, so it is located exactly. The knots of the thrust curve (kinks of the
vector field) are declared as jump times (`Rocket.jump_times`), so steps end on them. They
were once left to the error control, because a clipped step in a segment whose start time
depends on the parameters (the rail exit's) made diffrax's forward-mode derivative of the
step times blow up (d apogee / d drag scale -8.5e19 instead of -1197 m); segments have since
started at constant times (`simulate`), and the derivative is right with the knots declared.
Left undeclared, each of the LJ-M1650's 20 knots cost rejected steps and most of the solver's
error: the shared case with RocketPy took 250 steps for 3.4 mm of apogee (154 steps for
13 cm at 10 x looser tolerances), and takes 160 for 2.6 mm (the median of 16 dispersed
rockets, against a 1e-5 x tighter Dopri8 flight; 2026-12-25).

The rail (ECEF origin and direction, usable length) rides in the state as constant extra
states (`RailState`), set by `RailLaunchSite.initial_state`, so a dispersed launch site moves
it consistently; a rocket started with a zero `RailState` (`Rocket.initial_extra`) flies free
from the start. All of it is gradient-safe at zero airspeed.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from launchjax.aero import AbstractAerodynamics, AirData
from launchjax.environment import Environment
from launchjax.events import AltitudeCrossing
from launchjax.initial import initial_state
from launchjax.motor import SolidMotor
from launchjax.numerics import (
    check_finite,
    check_in_range,
    check_knots,
    check_nonnegative,
    check_positive,
    check_shape,
    interp1d,
    is_concrete,
    safe_atan2,
    safe_norm,
)
from launchjax.vehicle import AbstractVehicle, Loads

__all__ = ["RocketAerodynamics", "RailState", "Rocket", "RailLaunchSite"]

_LATERAL = jnp.array([0.0, 1.0, 1.0])


class RocketAerodynamics(AbstractAerodynamics):
    """Axial drag vs Mach (power on and off) and lifting surfaces (see the module docstring).

    Args:
        area: reference area S [m^2] (RocketPy: pi r^2 of the rocket's radius).
        drag_mach: (nd,) increasing Mach knots of the drag curves.
        cd_power_off: (nd,) axial drag coefficient without thrust [-].
        cd_power_on: (nd,) with the motor burning (default: the power-off curve).
        lift_mach: (nl,) increasing Mach knots of the surfaces' normal-force slopes.
        cn_alpha: (ns, nl) normal-force slope of each surface [1/rad], on S.
        x_cp: (ns,) each surface's centre of pressure, body x [m].
        drag_scale: factor on both drag curves (a dispersion or tuning knob), default 1.
    All curves are linear between the knots and clamped outside.
    """

    area: Float[Array, ""]
    drag_mach: Float[Array, " nd"]
    cd_power_off: Float[Array, " nd"]
    cd_power_on: Float[Array, " nd"]
    lift_mach: Float[Array, " nl"]
    cn_alpha: Float[Array, "ns nl"]
    x_cp: Float[Array, " ns"]
    drag_scale: Float[Array, ""]

    def __init__(
        self,
        area: ArrayLike,
        drag_mach: ArrayLike,
        cd_power_off: ArrayLike,
        cd_power_on: ArrayLike | None = None,
        lift_mach: ArrayLike = (0.0, 1.0),
        cn_alpha: ArrayLike = (),
        x_cp: ArrayLike = (),
        drag_scale: ArrayLike = 1.0,
    ):
        check_positive("area", area)
        check_knots("drag_mach", drag_mach, cd_power_off, "cd_power_off")
        cd_power_on = cd_power_off if cd_power_on is None else cd_power_on
        check_knots("drag_mach", drag_mach, cd_power_on, "cd_power_on")
        # Drag opposes the airspeed: a negative coefficient would be thrust (a table's sign
        # error flew to 8.5 x the apogee).
        check_nonnegative("cd_power_off", cd_power_off)
        check_nonnegative("cd_power_on", cd_power_on)
        check_knots("lift_mach", lift_mach)
        n_lift = np.shape(lift_mach)[0]
        x_cp = jnp.asarray(x_cp, dtype=float).reshape(-1)
        cn_alpha = jnp.asarray(cn_alpha, dtype=float)
        if x_cp.shape[0] == 0 and cn_alpha.size == 0:
            cn_alpha = jnp.zeros((0, n_lift))
        if cn_alpha.shape != (x_cp.shape[0], n_lift):
            raise ValueError(
                f"cn_alpha must have shape (n_surfaces, len(lift_mach)) = "
                f"({x_cp.shape[0]}, {n_lift}), got {cn_alpha.shape}"
            )
        for name, value in (("cn_alpha", cn_alpha), ("x_cp", x_cp)):
            check_finite(name, value)
        check_nonnegative("drag_scale", drag_scale)
        self.area = jnp.asarray(area, dtype=float)
        self.drag_mach = jnp.asarray(drag_mach, dtype=float)
        self.cd_power_off = jnp.asarray(cd_power_off, dtype=float)
        self.cd_power_on = jnp.asarray(cd_power_on, dtype=float)
        self.lift_mach = jnp.asarray(lift_mach, dtype=float)
        self.cn_alpha, self.x_cp = cn_alpha, x_cp
        self.drag_scale = jnp.asarray(drag_scale, dtype=float)

    def drag_coefficient(self, mach, powered) -> Array:
        """C_D [-] at Mach, power-on curve where `powered` (the motor burning)."""
        curves = jnp.stack([self.cd_power_on, self.cd_power_off], axis=1)
        on, off = interp1d(mach, self.drag_mach, curves)
        return self.drag_scale * jnp.where(powered, on, off)

    def loads(self, air: AirData, cg_b):
        """Power-off loads (`loads_at` with the motor out)."""
        return self.loads_at(air, cg_b, False)

    def loads_at(self, air: AirData, cg_b, powered) -> tuple[Array, Array]:
        """(force [N], moment about the CG [N m]), body axes; `powered`: motor burning."""
        axial = -air.qbar * self.area * self.drag_coefficient(air.mach, powered)
        force = jnp.stack([axial, 0.0, 0.0])
        moment = jnp.cross(-cg_b, force)

        # Each surface (rows): CP offset from the CG, local air velocity, angle of attack.
        r = jnp.stack([self.x_cp, 0.0 * self.x_cp, 0.0 * self.x_cp], axis=1) - cg_b
        v = air.v_air_b + jnp.cross(air.w_air_b, r)
        lateral = v * _LATERAL
        speed = safe_norm(v, axis=1)
        across = safe_norm(lateral, axis=1)
        alpha = safe_atan2(across, v[:, 0])
        # |v|^2 alpha e_lat = |v| (alpha / sin alpha) v_lat: exact derivative at alpha = 0.
        # (The series only near 0: near pi, tail first, alpha / sin alpha is large.)
        # sin alpha = |v_lat| / |v|, not jnp.sin(alpha): libm's sin of the three surfaces'
        # angles was 16 % of a flight of the shared RocketPy case (perf, 2026-12-25).
        # Exactly tail first (v_lat = 0, alpha = pi) the lift's direction is undefined and
        # v_lat is 0: the ratio is left finite (pi) there, so the lift is 0, not 0 / 0.
        sin_a = across / jnp.where(speed > 0, speed, 1.0)
        big = (sin_a > 1e-4) | (alpha > 1.0)
        ratio = jnp.where(
            big, alpha / jnp.where(big & (sin_a > 0), sin_a, 1.0), 1.0 + alpha**2 / 6.0
        )
        cn_a = interp1d(air.mach, self.lift_mach, self.cn_alpha.T)
        lift = (-0.5 * air.density * self.area * cn_a * speed * ratio)[:, None] * lateral
        return force + jnp.sum(lift, axis=0), moment + jnp.sum(jnp.cross(r, lift), axis=0)

    def center_of_pressure(self, mach) -> Array:
        """Body x [m] of the combined centre of pressure, sum CN_a,i x_i / sum CN_a,i."""
        cn = interp1d(mach, self.lift_mach, self.cn_alpha.T)
        return jnp.sum(cn * self.x_cp) / jnp.sum(cn)


class RailState(eqx.Module):
    """The launch rail, carried as constant extra states (all zero: no rail).

    Attributes:
        origin_e: CG position at ignition, ECEF [m].
        direction_e: unit vector up the rail, ECEF.
        exit_travel: CG travel along the rail [m] at which the rocket leaves it.
        gravity_along: component along the rail [m/s^2] of the apparent gravity
            g - w_E x (w_E x r) at the rail (< 0 up an inclined rail): what the thrust must
            overcome to release the rocket (constant while it is held to the Earth).
    """

    origin_e: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3))
    direction_e: Float[Array, "3"] = eqx.field(default_factory=lambda: jnp.zeros(3))
    exit_travel: Float[Array, ""] = eqx.field(default_factory=lambda: jnp.zeros(()))
    gravity_along: Float[Array, ""] = eqx.field(default_factory=lambda: jnp.zeros(()))


class Rocket(AbstractVehicle):
    """A single-stage unguided rocket on a rail (see the module docstring).

    Args:
        motor: the `SolidMotor`, mounting geometry in this rocket's body coordinates.
        dry_mass: mass of the rocket without its motor [kg].
        dry_cg: its CG, body x [m].
        dry_inertia: its (axial, lateral, lateral) inertia about dry_cg [kg m^2].
        aero: `RocketAerodynamics`.
        rail_button: body x [m] of the forward rail button, the last to leave the rail
            (default: at the nozzle, i.e. the whole rail length is usable).
    """

    motor: SolidMotor
    dry_mass: Float[Array, ""]
    dry_cg: Float[Array, ""]
    dry_inertia: Float[Array, "3"]
    aero: RocketAerodynamics
    rail_button: Float[Array, ""]

    def __init__(
        self,
        motor: SolidMotor,
        dry_mass: ArrayLike,
        dry_cg: ArrayLike,
        dry_inertia: ArrayLike,
        aero: RocketAerodynamics,
        rail_button: ArrayLike | None = None,
    ):
        if not isinstance(motor, SolidMotor):
            raise ValueError(f"motor must be a SolidMotor, got {type(motor).__name__}")
        if not isinstance(aero, RocketAerodynamics):
            raise ValueError(f"aero must be a RocketAerodynamics, got {type(aero).__name__}")
        check_positive("dry_mass", dry_mass)
        check_finite("dry_cg", dry_cg)
        check_shape("dry_inertia", dry_inertia, (3,))
        check_positive("dry_inertia", dry_inertia)
        rail_button = motor.nozzle_position if rail_button is None else rail_button
        check_finite("rail_button", rail_button)
        self.motor, self.aero = motor, aero
        self.dry_mass = jnp.asarray(dry_mass, dtype=float)
        self.dry_cg = jnp.asarray(dry_cg, dtype=float)
        self.dry_inertia = jnp.asarray(dry_inertia, dtype=float)
        self.rail_button = jnp.asarray(rail_button, dtype=float)

    # --- masses ------------------------------------------------------------------------

    def burnout_mass(self) -> Array:
        """Mass [kg] with the propellant spent: rocket and motor case."""
        return self.dry_mass + self.motor.dry_mass

    def mass0(self):
        return self.burnout_mass() + self.motor.propellant_mass

    def _parts(self, m):
        motor = self.motor
        m_p = jnp.asarray(m, dtype=float) - self.burnout_mass()
        masses = jnp.stack([self.dry_mass, motor.dry_mass, m_p])
        xs = jnp.stack([self.dry_cg, motor.dry_cg, motor.propellant_cg])
        own = jnp.stack(
            [
                self.dry_inertia,
                motor.dry_inertia,
                motor.propellant_inertia * m_p / motor.propellant_mass,
            ]
        )
        return masses, xs, own

    def cg(self, m, phase=0):
        masses, xs, _ = self._parts(m)
        return jnp.stack([jnp.sum(masses * xs) / jnp.sum(masses), 0.0, 0.0])

    def inertia(self, m, phase=0):
        masses, xs, own = self._parts(m)
        x_cg = jnp.sum(masses * xs) / jnp.sum(masses)
        lateral = jnp.sum(own[:, 1] + masses * (xs - x_cg) ** 2)
        return jnp.diag(jnp.stack([jnp.sum(own[:, 0]), lateral, lateral]))

    def jump_times(self) -> Array:
        """The thrust curve's knots [s]: its slope changes there."""
        return self.motor.jump_times()

    def rail_offset(self) -> Array:
        """|x_button - x_nozzle| [m]: rail length the rocket itself covers at ignition."""
        return jnp.abs(self.rail_button - self.motor.nozzle_position)

    # --- phases ------------------------------------------------------------------------

    @property
    def n_phases(self) -> int:
        return 4

    def phase_event_names(self):
        return ("liftoff", "rail_exit", "burnout")

    def initial_extra(self):
        return RailState()

    def held(self, phase):
        return phase == 0

    def _rail_margin(self, t, state):
        """Specific force along the rail [m/s^2] of the rocket held on it: thrust / m plus the
        apparent gravity along the rail (aerodynamic forces at rest are neglected); the
        rocket is released where this crosses zero."""
        return self.motor.thrust(t) / state.m + state.extra.gravity_along

    def initial_phase(self, t, state, diag):
        rail = state.extra
        no_rail = (rail.exit_travel <= 0) | (jnp.sum(rail.direction_e**2) == 0)
        on_rail = jnp.where(self._rail_margin(t, state) > 0, 1, 0)
        burnt = t >= self.motor.burnout_time
        return jnp.where(no_rail, jnp.where(burnt, 3, 2), on_rail)

    def phase_end(self, phase, t, state, diag, t_phase, constants):
        rail = state.extra
        travel = rail.direction_e @ (diag.r_e - rail.origin_e)
        return jnp.where(
            phase == 0,
            -self._rail_margin(t, state),
            jnp.where(
                phase == 1,
                rail.exit_travel - travel,
                jnp.where(phase == 2, self.motor.burnout_time - t, 1.0),
            ),
        )

    def transition(self, phase, t, state):
        # A rocket whose motor burns out on the rail leaves it unpowered: straight to the
        # coast (phase 3; the burn's end is a fall through zero, which, already past, would
        # never come: the power-on drag curve and no burnout event for the whole flight).
        burnt = (phase == 1) & (t >= self.motor.burnout_time)
        return jnp.where(burnt, 3, phase + 1), state

    # --- loads -------------------------------------------------------------------------

    def loads(self, t, state, cond, cg_b, phase):
        motor = self.motor
        burning = phase < 3
        thrust = jnp.where(burning, motor.thrust(t), 0.0)
        m_dot = -thrust / motor.exhaust_velocity
        aero_f, aero_m = self.aero.loads_at(cond.air, cg_b, burning)
        thrust_b = jnp.stack([thrust, 0.0, 0.0])
        lever = motor.nozzle_position - cg_b[0]
        r2 = motor.nozzle_radius**2
        gyration = jnp.stack([0.5 * r2, 0.25 * r2 + lever**2, 0.25 * r2 + lever**2])
        jet_m = m_dot * gyration * cond.air.w_air_b
        force = aero_f + thrust_b  # thrust on the axis, through the CG: no moment
        moment = aero_m + jet_m
        rail_f, rail_m = self._rail_loads(state, cond, force, m_dot)
        on_rail = phase == 1
        return Loads(
            force_b=jnp.where(on_rail, rail_f, force),
            moment_b=jnp.where(on_rail, rail_m, moment),
            m_dot=m_dot,
            extra_dot=jax.tree.map(jnp.zeros_like, state.extra),
            aero_force_b=aero_f,
            aero_moment_b=aero_m,
            thrust_b=thrust_b,
            gimbal=jnp.zeros(2),
        )

    def _rail_loads(self, state, cond, force_b, m_dot):
        """Total force and moment that keep the rocket on the rail (module docstring)."""
        m, w = state.m, state.w_b
        omega = cond.omega_i
        d_i = cond.dcm_ei.T @ state.extra.direction_e
        v_rel = state.v_i - jnp.cross(omega, state.r_i)
        centripetal = jnp.cross(omega, jnp.cross(omega, state.r_i))
        s_ddot = d_i @ (cond.dcm_ib @ force_b / m + cond.gravity_i - centripetal)
        a_i = s_ddot * d_i + 2.0 * jnp.cross(omega, v_rel) + centripetal
        rail_f = m * (cond.dcm_ib.T @ (a_i - cond.gravity_i))
        inertia = self.inertia(m)
        w_dot = -jnp.cross(w, cond.dcm_ib.T @ omega)
        rail_m = inertia @ w_dot + jnp.cross(w, inertia @ w) + self.inertia_rate(m, m_dot, 1) @ w
        return rail_f, rail_m


class RailLaunchSite(eqx.Module):
    """A launch rail fixed to the Earth: where it stands, where it points, how long it is.

    The rocket starts at rest on the Earth with its CG at (latitude, longitude, altitude)
    and its axis along the rail: 3-2-1 Euler angles w.r.t. NED (heading, inclination, 0), so
    the rail points at `heading` (clockwise from north) and `inclination` above the horizon
    (RocketPy's `heading` and `inclination`). It offers `LaunchSite`'s interface
    (`initial_state`, `plane_normal_i`, `tower_clear`), so `FlightModel` and `MonteCarlo`
    rebuild the start (mass, rail) after dispersing the rocket or the site.

    Args:
        latitude, longitude: geodetic [rad]; altitude: height of the CG at ignition [m].
        heading: rail azimuth [rad]; inclination: rail elevation [rad], in (0, pi/2].
        rail_length: [m] (> 0); the usable part is rail_length - `Rocket.rail_offset()`.
    """

    latitude: Float[Array, ""]
    longitude: Float[Array, ""]
    altitude: Float[Array, ""]
    heading: Float[Array, ""]
    inclination: Float[Array, ""]
    rail_length: Float[Array, ""]

    def __init__(
        self, latitude, longitude, altitude, rail_length, heading=0.0, inclination=jnp.pi / 2
    ):
        check_in_range("latitude", latitude, -jnp.pi / 2, jnp.pi / 2)
        for name, value in (("longitude", longitude), ("altitude", altitude), ("heading", heading)):
            check_finite(name, value)
        check_in_range("inclination", inclination, 1e-6, jnp.pi / 2)
        check_positive("rail_length", rail_length)
        self.latitude = jnp.asarray(latitude, dtype=float)
        self.longitude = jnp.asarray(longitude, dtype=float)
        self.altitude = jnp.asarray(altitude, dtype=float)
        self.heading = jnp.asarray(heading, dtype=float)
        self.inclination = jnp.asarray(inclination, dtype=float)
        self.rail_length = jnp.asarray(rail_length, dtype=float)

    def direction_n(self) -> Float[Array, "3"]:
        """Unit vector up the rail, NED."""
        ce, se = jnp.cos(self.inclination), jnp.sin(self.inclination)
        return jnp.stack([ce * jnp.cos(self.heading), ce * jnp.sin(self.heading), -se])

    def rail(self, env: Environment, rocket: Rocket, t0=0.0) -> RailState:
        """The rail as the rocket's extra states (origin and direction in ECEF)."""
        c_ne = env.shape.dcm_ne(self.latitude, self.longitude)
        origin_e = env.shape.ecef(self.latitude, self.longitude, self.altitude)
        direction_e = c_ne.T @ self.direction_n()
        c_ie = env.dcm_ei(t0).T
        r_i, omega = c_ie @ origin_e, env.omega_i()
        apparent = env.gravity.acceleration(r_i) - jnp.cross(omega, jnp.cross(omega, r_i))
        exit_travel = self.rail_length - rocket.rail_offset()
        if is_concrete(exit_travel) and not float(exit_travel) > 0:
            raise ValueError(
                f"rail_length = {float(self.rail_length):g} m must exceed the rocket's "
                f"rail_offset() = {float(rocket.rail_offset()):g} m (|rail_button - "
                "nozzle_position|, the rail it covers at ignition): nothing left to guide it"
            )
        return RailState(
            origin_e=origin_e,
            direction_e=direction_e,
            exit_travel=exit_travel,
            gravity_along=(c_ie @ direction_e) @ apparent,
        )

    def initial_state(self, env: Environment, vehicle: Rocket, t0=0.0):
        """The rocket on the rail at t0: axis along the rail, at rest on the Earth."""
        if not isinstance(vehicle, Rocket):
            raise ValueError(f"a RailLaunchSite launches a Rocket, got {type(vehicle).__name__}")
        return initial_state(
            env,
            latitude=self.latitude,
            longitude=self.longitude,
            altitude=self.altitude,
            mass=vehicle.mass0(),
            euler_ned=jnp.stack([self.heading, self.inclination, 0.0]),
            rates_relative_to="earth",
            t0=t0,
            extra=self.rail(env, vehicle, t0),
        )

    def plane_normal_i(self, env: Environment, t0=0.0) -> Float[Array, "3"]:
        """Unit normal of the vertical plane of the rail in ECI at t0: up x (rail heading)."""
        c_ne = env.shape.dcm_ne(self.latitude, self.longitude)
        ahead = jnp.cos(self.heading) * c_ne[0] + jnp.sin(self.heading) * c_ne[1]
        return env.dcm_ei(t0).T @ jnp.cross(-c_ne[2], ahead)

    def tower_clear(self) -> AltitudeCrossing:
        """Event: the CG has climbed rail_length sin(inclination) above its start, so the
        nozzle, at the rail's foot at ignition, passes the height of the rail's top."""
        top = self.altitude + self.rail_length * jnp.sin(self.inclination)
        return AltitudeCrossing(top, name="tower_clear")
