"""The CPG of Matos & Santos (2014) as a pure step function: phases, joint targets, events.

``Cpg.step(dt, load_left, load_right)`` advances the state by dt seconds with the measured foot
loads (total newtons per foot) and returns the twelve leg joint targets in degrees, the two
phases and the phase-regulation events of that step. No I/O, no clock, no logging, no
randomness: the same calls give the same outputs. Equations (docs/cpg.md), per leg i
with o the other leg:

    rhythm:   r_i = (omega + k sin(phi_o - phi_i + pi)) / (1 + tau_del D_i)
              dphi_i/dt = r_i + tau_adv V_i
    pattern:  dz_j/dt = (-alpha (z_j - O_j) + sum_m A_m du_m,j/dphi * r_i) / (1 + tau_adv V_i)
                        + sum_m dA_m/dt u_m,j(phi_i)

with u_m,j the unit profile (weight x shape) primitive m adds to joint j and A_m its amplitude
(its profile p_m,j = A_m u_m,j), D_i = a_del (1 - delta_i) + b_del beta_i (a hold) and
V_i = a_adv delta_i + b_adv (1 - delta_i) (an advance), the windows of Eq. 25-35 and two
contact flags per foot, both with hysteresis (thresholds and their reasons in darwind.cpg.params):

- delta_i, loaded: Eq. 27's flag, taken on the foot's share of the weight, s_i = load_i /
  (load_L + load_R): on above load_share_on, off below load_share_off. It decides touchdown
  (a_adv, a_del) and the early unload (b_adv).
- beta_i, bearing: the foot carries (nearly) the whole body, s_i above bearing_share_on, until
  it falls below bearing_share_off. Only the stance-to-swing hold (b_del) uses it: at
  phi = -pi/2 the balancing sway is zero and a foot about to lift normally still carries most of
  the weight, so a hold on delta would fire at every lift-off and freeze the very sway that
  unloads the foot (the paper warns, 5.4, that a low stance-to-swing threshold halts stepping).
- Both rest on an absolute floor per foot (load_threshold_L/R, load_hysteresis, in N, from the
  FSR calibration): below threshold - h/2 a foot is in the air, both flags off; a share can
  switch a flag on only above threshold + h/2. A NaN load (no reading) keeps that foot's flags,
  and its last reading stands in for it in the other foot's share.
- An early touchdown (a_adv) is a foot loaded again after it was lifted: a leg that has not seen
  its foot unloaded since it last entered stance does not advance. At the start of a walk the
  first swing foot may never leave the ground; jumping its phase to stance then would skip the
  step (measured: Table 1 fell within 2 s).

The coupling is written with phi_o - phi_i: the paper prints phi_i - phi_o, which locks the legs
in phase. The forcing uses r_i, the rhythm rate: during a hold r_i ~ 0 so the joints stop
(Eq. 30's text), and during an advance the forcing is divided by 1 + tau_adv so the joints hold
while the phase jumps (Eq. 29). Taking the full dphi/dt in the forcing would instead drag z
along the profile through the jump. The forcing is the profile's whole time derivative,
d(A p)/dt, so it includes the amplitudes' own rate (+-amplitude_ramp while one moves): z - O
then tracks sum A p, high-passed by alpha, through any ramp, and an amplitude change takes effect
without an alpha transient. Without that term a ramp from standing leaves z - O = integral of
A dp, off A p by -integral of p dA, which decays only as exp(-alpha t): at alpha = 1, Table 1's
balancing sway sat 5.5 deg off its offset in the first step cycle and the robot fell at start.

Integration, at the caller's dt (the loop's 8 ms), no substeps:

- Phase: explicit Euler. Locked in anti-phase the coupling vanishes and the rate is constant,
  so Euler is exact there; while locking, its error is of order k dt^2 per step.
- Joints: the forcing is integrated exactly. Over a step the integral of d(A p)/dt is the
  profile's change, along the phase path and with the amplitudes' change, so with q the summed
  profile sum A p of a leg's joint,
      z(t+h) - O = (z(t) - O) exp(-alpha h) + (q(t+h) - q(t)) (1 + exp(-alpha h)) / 2,
  the exponential integrator with the trapezoid rule for the alpha-filtered part (exact for
  constant q and for alpha -> 0, second order otherwise). Plain Euler at 8 ms lags the forcing
  by dt/2 and misses the knee by up to A_knee max|b'| omega dt/2 = 1 deg at Table 2; this
  stays within 0.004 deg of a fine RK4 reference on every joint over 10 s of Table 2 walking
  from rest, the start ramp included, 0.03 deg while the legs lock from 0.7 rad apart
  (tests/cpg/test_cpg_integration.py).
- Amplitudes move once per step, by at most ``amplitude_ramp`` dt, and q's change splits by the
  product rule, (A1 - A0) p(phi0) + A1 (p(phi1) - p(phi0)), both parts with the trapezoid weight
  (a ramp's change is spread over the step, not made at its start). z follows an amplitude, so
  its continuity is the ramp's: a step moves a joint by at most amplitude_ramp dt max|u| per
  moving amplitude on top of the phase part, while an amplitude_ramp of 10000 (a step) makes z
  jump by the change of A p; only the high-pass's share of the change (its cycle mean, above
  all) is left to settle at alpha.
- Advances: V_i is 1 only inside its window, so a step in which the advancing phase reaches the
  window's edge is split there: the advance up to the edge, the nominal equations for the rest.
  The phase lands just past pi/2 (or -pi/2) whatever tau_adv * dt is, and with the default
  tau_adv an early touchdown is acted on within the step that reports it.

A step builds no containers: the state lives in preallocated lists and __slots__ attributes
and is mutated in place, the returned StepOutput included; what a step allocates is Python's
float temporaries, loop iterators and one small record per event. Plain floats, not numpy: the
twelve-joint update alone measured 2.4 us in floats against 3.0 us as numpy arrays here, and
numpy's per-call overhead weighs more on the robot's Atom.

Why one file of ~580 lines: its first 80 state the equations, and the rest is one object, the
CPG's state and the step over it. The rhythm, the pattern and the regulation read and write the
same per-leg state within one step; split into objects of their own, every one of those reads
would go through one more object, on the path the paragraph above keeps lean.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from math import cos, exp, sin
from pathlib import Path

from darwind.cpg.conventions import HALF_PI, JOINTS, N_JOINTS, SIDES, TWO_PI
from darwind.cpg.params import (OFFSET_NAMES, ParamError, Value, check_param, check_params,
                                load_preset)
from darwind.cpg.primitives import PrimitiveSet, load_primitives
from darwind.settings.keys import Key

PI = math.pi

A_ADV, A_DEL, B_ADV, B_DEL = "a_adv", "a_del", "b_adv", "b_del"
MECHANISMS: Mapping[str, str] = {
    A_ADV: "early touchdown (loaded again after lift-off) in late swing (0 <= phi < pi/2): "
           "phase advanced to stance, joints held",
    A_DEL: "no touchdown at the swing-to-stance boundary (|phi - pi/2| < w): phase held",
    B_ADV: "early unload in late stance (-pi <= phi < -pi/2): phase advanced to swing, joints held",
    B_DEL: "foot still bearing the body at the stance-to-swing boundary (|phi + pi/2| < w): "
           "phase held",
}
"""The four phase-regulation mechanisms (Eq. 25-37) by the name events carry."""

_SWITCHES = {"reg_a_adv": A_ADV, "reg_a_del": A_DEL, "reg_b_adv": B_ADV, "reg_b_del": B_DEL}
_ZEROS = (0.0,) * N_JOINTS
_INITIAL_PHASES = (-HALF_PI, HALF_PI)  # left about to lift off, right about to touch down


@dataclass(frozen=True, slots=True)
class CpgEvent:
    """One phase-regulation trigger: which mechanism, on which leg, at what phase and CPG time."""

    mechanism: str  # a key of MECHANISMS
    leg: str        # "L" or "R"
    phase: float    # the leg's phase when it triggered, rad
    time: float     # CPG time (the sum of the dt given to step) at the start of that step, s


@dataclass(slots=True)
class StepOutput:
    """What one step produced. The Cpg reuses this object: copy what you keep past the next step."""

    time: float                 # CPG time after the step, s
    targets: list[float]        # 12 joint targets, deg, in conventions.TARGET_NAMES order
    phases: list[float]         # [phi_L, phi_R], rad in [-pi, pi)
    loaded: list[bool]          # [delta_L, delta_R]: touched down (the swing-to-stance test)
    bearing: list[bool]         # [beta_L, beta_R]: bears the body (the stance-to-swing test)
    active: list[str | None]    # per leg, the regulation mechanism acting this step, or None
    events: list[CpgEvent]      # mechanisms that started acting this step


class Cpg:
    """Two coupled phase oscillators driving six pattern generators per leg, with regulation.

    A new Cpg stands in its offset posture, amplitudes at zero, phases (-pi/2, pi/2): the left
    leg about to lift off. start() ramps the amplitudes up to their commanded values and the
    phases run; stop() ramps them down, after which the phases freeze, regulation rests and the
    joints decay onto their offsets at rate alpha; ``stopped`` turns true once every joint is
    within ``stop_tolerance`` of its offset, about ramp time + ln(residual / tolerance) / alpha
    (5.6 to 5.7 s at Table 2: 2 s of ramp, then a residual of 3.6 to 3.9 deg on the knee, by
    the phase: the residual is minus the alpha-low-pass of sum A p, mostly the knee bell's mean
    that the high-pass took out while walking).
    """

    name = "cpg"   # the engine's name in telemetry (darwind.gait)

    __slots__ = (
        "_specs", "_values", "_amp_index", "_amp_cmd", "_amp_eff", "_uses", "_slots",
        "_coef", "_bells", "_shapes", "_delta", "_dq", "_z", "_offsets", "_phase",
        "_out", "_time", "_walking", "_running", "_ramping", "_omega", "_k", "_alpha",
        "_ramp_rate", "_stop_tol", "_reg", "_mech_on", "_tau_adv", "_tau_del", "_w_a", "_w_b",
        "_on", "_off", "_d_on", "_d_off", "_b_on", "_b_off", "_last", "_lifted", "_dt", "_E",
        "_H",
    )

    def __init__(self, params: Mapping[str, Value] | None = None,
                 primitives: PrimitiveSet | None = None) -> None:
        """Build a CPG standing in its offset posture; params default to Table 2 (PARAMS)."""
        primitives = primitives if primitives is not None else load_primitives()
        self._specs: dict[str, Key] = primitives.specs()
        self._values: dict[str, Value] = check_params(params or {}, self._specs)
        names = [n for n, s in self._specs.items() if n.startswith("A_") and s.unit == "deg"]
        self._amp_index = {name: i for i, name in enumerate(names)}
        self._amp_cmd = [float(self._values[n]) for n in names]
        self._amp_eff = [0.0] * len(names)
        self._compile(primitives)
        self._z = [0.0] * (2 * N_JOINTS)
        self._offsets = [0.0] * N_JOINTS
        self._phase = [0.0, 0.0]
        self._out = StepOutput(0.0, [0.0] * (2 * N_JOINTS), [0.0, 0.0], [True, True],
                               [True, True], [None, None], [])
        self._last = [0.0, 0.0]
        self._lifted = [False, False]
        self._mech_on = dict.fromkeys(MECHANISMS, True)
        self._dt = 0.0
        for name, value in self._values.items():
            self._apply(name, value)
        self.reset()

    @classmethod
    def from_preset(cls, name: str | Path, primitives: PrimitiveSet | None = None) -> Cpg:
        """A CPG with a shipped preset ("table1", "table2", "table3") or a preset YAML file."""
        specs = (primitives if primitives is not None else load_primitives()).specs()
        return cls(load_preset(name, specs), primitives)

    # ---------------------------------------------------------------- parameters

    @property
    def specs(self) -> Mapping[str, Key]:
        """Every settable parameter of this CPG (PARAMS plus the primitive set's amplitudes)."""
        return self._specs

    def get(self, name: str) -> Value:
        """The commanded value of a parameter (amplitudes: the target, not the ramped value)."""
        if name not in self._values:
            check_param(self._specs, name, None)
        return self._values[name]

    def params(self) -> dict[str, Value]:
        """A copy of every parameter's commanded value."""
        return dict(self._values)

    def set(self, name: str, value: Value) -> None:
        """Change a parameter at run time, validated against its spec; targets stay continuous."""
        value = check_param(self._specs, name, value)
        if self._values[name] != value:
            self._values[name] = value
            self._apply(name, value)

    def set_walk(self, compass: float, turn: float, lateral: float = 0.0) -> None:
        """The common walk command (darwind.gait): A_compass and A_turn, degrees. The CPG has no
        sideways step: a lateral other than 0 is refused, and nothing changes."""
        if lateral != 0.0:
            raise ParamError(f"lateral: {lateral!r}: the CPG cannot step sideways (none of its "
                             f"primitives moves a foot sideways); use the ZMP engine, or 0")
        compass = check_param(self._specs, "A_compass", compass)
        turn = check_param(self._specs, "A_turn", turn)
        self.set("A_compass", compass)
        self.set("A_turn", turn)

    def walk_command(self) -> tuple[float, float, float]:
        """(compass, turn, lateral) of the command in force: A_compass, A_turn, and 0."""
        return float(self._values["A_compass"]), float(self._values["A_turn"]), 0.0

    def _apply(self, name: str, value: Value) -> None:
        """Carry one validated value into the hot-path state."""
        index = self._amp_index.get(name)
        if index is not None:
            self._amp_cmd[index] = value
            self._ramping = True
        elif name in OFFSET_NAMES:
            self._offsets[OFFSET_NAMES.index(name)] = value
        elif name == "omega":
            self._omega = value
        elif name == "k":
            self._k = value
        elif name == "alpha":
            self._alpha = value
            self._dt = 0.0  # recompute the step's decay factors
        elif name == "amplitude_ramp":
            self._ramp_rate = value
        elif name == "stop_tolerance":
            self._stop_tol = value
        elif name == "regulation":
            self._reg = value
        elif name in _SWITCHES:
            self._mech_on[_SWITCHES[name]] = bool(value)
        elif name == "tau_adv":
            self._tau_adv = value
        elif name == "tau_del":
            self._tau_del = value
        elif name == "w_a_del":
            self._w_a = value
        elif name == "w_b_del":
            self._w_b = value
        elif name.startswith(("load_", "bearing_")):
            v = self._values
            half = 0.5 * v["load_hysteresis"]
            thresholds = (v["load_threshold_L"], v["load_threshold_R"])
            self._on = [t + half for t in thresholds]
            self._off = [t - half for t in thresholds]
            self._d_on, self._d_off = v["load_share_on"], v["load_share_off"]
            self._b_on, self._b_off = v["bearing_share_on"], v["bearing_share_off"]
        else:
            raise ParamError(f"{name}: the CPG has no use for this parameter")

    # ---------------------------------------------------------------- primitives

    def _compile(self, primitives: PrimitiveSet) -> None:
        """Turn the enabled primitives into per-leg terms on a few shared basis functions.

        All sinusoids merge onto cos(phi) and sin(phi), since A w cos(phi + psi) =
        A w cos(psi) cos(phi) - A w sin(psi) sin(phi); bells with the same (psi, sigma) share one
        exp. Basis 0 is cos, 1 is sin, 2 + g is bell g. Each leg gets a list of slots (joint,
        basis) with one coefficient each, the sum of weight x amplitude over the amplitudes that
        drive it; ``_uses[a]`` lists the (leg, slot, weight, z index, basis) that amplitude a
        contributes to, so an amplitude change updates only its own coefficients and joints.
        """
        bells: list[tuple[float, float]] = []
        raw: list[dict[tuple[int, int, int], float]] = [{}, {}]
        for primitive in primitives.enabled:
            parts: tuple[tuple[int, float], ...]
            if primitive.shape == "bell" and primitive.sigma is not None:   # a bell has its sigma
                key = (primitive.psi, 0.5 / (primitive.sigma * primitive.sigma))
                if key not in bells:
                    bells.append(key)
                parts = ((2 + bells.index(key), 1.0),)
            else:
                parts = ((0, math.cos(primitive.psi)), (1, -math.sin(primitive.psi)))
            for leg, side in enumerate(SIDES):
                for joint, combo in primitive.side_weights(side).items():
                    j = JOINTS.index(joint)
                    for basis, factor in parts:
                        if abs(factor) < 1e-12:  # cos(pi/2) and friends: exactly nothing
                            continue
                        for amp, w in combo.items():
                            key3 = (j, basis, self._amp_index[amp])
                            raw[leg][key3] = raw[leg].get(key3, 0.0) + factor * w
        self._bells = tuple(bells)
        self._slots = [tuple(dict.fromkeys((j, b) for j, b, _ in terms)) for terms in raw]
        self._coef = [[0.0] * len(slots) for slots in self._slots]
        uses: list[list[tuple[int, int, float, int, int]]] = [[] for _ in self._amp_index]
        for leg, terms in enumerate(raw):
            for (j, b, a), w in terms.items():
                uses[a].append((leg, self._slots[leg].index((j, b)), w, N_JOINTS * leg + j, b))
        self._uses = tuple(tuple(u) for u in uses)
        self._delta = [0.0] * (2 + len(bells))
        self._dq = [0.0] * N_JOINTS

    def _set_coefficients(self, amplitudes: list[float]) -> None:
        """Recompute every coefficient from these amplitudes, exactly."""
        for coef in self._coef:
            coef[:] = [0.0] * len(coef)
        for amp, uses in enumerate(self._uses):
            value = amplitudes[amp]
            for leg, slot, w, _, _ in uses:
                self._coef[leg][slot] += w * value

    def _shapes_at(self, phase: float) -> list[float]:
        """The basis functions (cos, sin, bells) at a phase."""
        values = [cos(phase), sin(phase)]
        for psi, k2 in self._bells:
            x = (phase + psi + PI) % TWO_PI - PI
            values.append(exp(-k2 * x * x))
        return values

    # ---------------------------------------------------------------- walking state

    def reset(self, phase_left: float = _INITIAL_PHASES[0],
              phase_right: float = _INITIAL_PHASES[1]) -> None:
        """Stand still in the offset posture with the given phases; amplitudes at zero."""
        self._phase[:] = [(phase_left + PI) % TWO_PI - PI, (phase_right + PI) % TWO_PI - PI]
        self._shapes = [self._shapes_at(p) for p in self._phase]
        self._z[:] = self._offsets * 2
        self._amp_eff[:] = [0.0] * len(self._amp_eff)
        self._set_coefficients(self._amp_eff)
        self._walking = self._running = self._ramping = False
        self._time = 0.0
        out = self._out
        out.time = 0.0
        out.targets[:] = self._z
        out.phases[:] = self._phase
        out.loaded[:] = [True, True]
        out.bearing[:] = [True, True]
        self._lifted[:] = [False, False]
        out.active[:] = [None, None]
        out.events.clear()

    def start(self) -> None:
        """Start walking: the amplitudes ramp up from where they are to their commanded values."""
        self._walking = self._running = self._ramping = True

    def stop(self) -> None:
        """Stop walking: the amplitudes ramp to zero, then the joints settle on their offsets."""
        self._walking = False
        self._ramping = True

    @property
    def walking(self) -> bool:
        """True from start() until stop()."""
        return self._walking

    @property
    def stopped(self) -> bool:
        """True when not walking, every amplitude is zero and every joint is at its offset."""
        if self._running:
            return False
        tol = self._stop_tol
        z, off = self._z, self._offsets
        return all(abs(z[i] - off[i % N_JOINTS]) <= tol for i in range(2 * N_JOINTS))

    @property
    def time(self) -> float:
        """CPG time: the sum of every dt stepped since the last reset, s."""
        return self._time

    @property
    def phases(self) -> tuple[float, float]:
        """(phi_L, phi_R), rad in [-pi, pi)."""
        return self._phase[0], self._phase[1]

    @property
    def targets(self) -> list[float]:
        """A copy of the current 12 joint targets (what the last step returned), deg."""
        return list(self._z)

    @property
    def amplitudes(self) -> dict[str, float]:
        """The amplitudes acting now (ramped), by name."""
        return {name: self._amp_eff[i] for name, i in self._amp_index.items()}

    def offset_posture(self) -> list[float]:
        """The 12 offsets in target order: where the joints rest when standing or stopped."""
        return self._offsets * 2

    # ---------------------------------------------------------------- the step

    def _ramp(self, dt: float) -> None:
        """Move every amplitude towards its target (commanded, or 0 when stopping).

        The forcing is d(A p)/dt, the amplitudes' own rate included, split by the discrete
        product rule c1 b1 - c0 b0 = (c1 - c0) b0 + c1 (b1 - b0): here each moving amplitude's
        coefficients take their change and z takes that change times the shapes b0 (the legs
        have not moved yet), pre-scaled by H / E so that _move's decay E leaves it the
        trapezoid weight H its phase part c1 (b1 - b0) gets. When nothing moves any more the
        coefficients are recomputed exactly and the ramp ends.
        """
        limit = self._ramp_rate * dt
        walking = self._walking
        cmd, eff, coef, z, shapes = self._amp_cmd, self._amp_eff, self._coef, self._z, self._shapes
        gain = self._H / self._E
        moved = False
        for i, a in enumerate(eff):
            target = cmd[i] if walking else 0.0
            if a == target:
                continue
            moved = True
            # within one step's reach (with a rounding's grace) land exactly on the target
            if target - a > limit * (1.0 + 1e-9):
                target = a + limit
            elif a - target > limit * (1.0 + 1e-9):
                target = a - limit
            eff[i] = target
            change = target - a
            for leg, slot, w, zi, basis in self._uses[i]:
                coef[leg][slot] += w * change
                z[zi] += w * change * gain * shapes[leg][basis]
        if moved:
            return
        self._set_coefficients(eff)
        self._ramping = False
        if not walking:
            self._running = False

    def _move(self, leg: int, phase: float, decay: float, gain: float) -> None:
        """Take a leg to phase: z_j <- O_j + (z_j - O_j) decay + (profile change_j) gain."""
        shapes, delta = self._shapes[leg], self._delta
        c, s = cos(phase), sin(phase)  # the basis functions of _shapes_at, inlined
        delta[0] = c - shapes[0]
        delta[1] = s - shapes[1]
        shapes[0] = c
        shapes[1] = s
        n = 2
        for psi, k2 in self._bells:
            x = (phase + psi + PI) % TWO_PI - PI
            b = exp(-k2 * x * x)
            delta[n] = b - shapes[n]
            shapes[n] = b
            n += 1
        dq = self._dq
        dq[:] = _ZEROS
        for (j, basis), coef in zip(self._slots[leg], self._coef[leg]):
            dq[j] += coef * delta[basis]
        z, offsets = self._z, self._offsets
        base = N_JOINTS * leg
        for j in range(N_JOINTS):
            o = offsets[j]
            z[base + j] = o + (z[base + j] - o) * decay + dq[j] * gain

    def _leg(self, leg: int, phi: float, other: float, loaded: bool, bearing: bool, dt: float,
             t0: float) -> None:
        """Regulate and advance one leg by dt (see the module docstring for the equations)."""
        rate = self._omega + self._k * sin(other - phi + PI)
        mech = None
        if self._reg:
            on = self._mech_on
            if phi >= 0.0:  # the swing-to-stance windows: touchdown (delta) decides
                if loaded:  # a touchdown: loaded again after the foot was lifted
                    if on[A_ADV] and phi < HALF_PI and self._lifted[leg]:
                        mech = A_ADV
                elif on[A_DEL] and abs(phi - HALF_PI) < self._w_a:
                    mech = A_DEL
            elif phi < -HALF_PI:  # late stance: an unloaded foot (not delta) advances
                if on[B_ADV] and not loaded:
                    mech = B_ADV
                elif on[B_DEL] and bearing and phi > -HALF_PI - self._w_b:
                    mech = B_DEL
            elif on[B_DEL] and bearing and phi < self._w_b - HALF_PI:
                mech = B_DEL
        out = self._out
        if mech is not out.active[leg]:
            if mech is not None:
                out.events.append(CpgEvent(mech, SIDES[leg], phi, t0))
            out.active[leg] = mech
        if mech is A_ADV or mech is B_ADV:
            edge = HALF_PI if mech is A_ADV else -HALF_PI
            fast = rate + self._tau_adv
            slow = 1.0 / (1.0 + self._tau_adv)
            held = (edge - phi) / fast
            if held >= dt:
                phi += fast * dt
                self._move(leg, phi, 1.0 - self._alpha * dt * slow, rate / fast * slow)
            else:
                self._move(leg, edge, 1.0 - self._alpha * held * slow, rate / fast * slow)
                rest = dt - held
                phi = edge + (self._omega + self._k * sin(other - edge + PI)) * rest
                decay = exp(-self._alpha * rest)
                self._move(leg, phi, decay, 0.5 * (1.0 + decay))
        else:
            if mech is not None:
                rate /= 1.0 + self._tau_del
            phi += rate * dt
            self._move(leg, phi, self._E, self._H)
        if phi >= PI:
            phi -= TWO_PI
        elif phi < -PI:
            phi += TWO_PI
        if not loaded:
            self._lifted[leg] = True
        elif self._phase[leg] < HALF_PI <= phi:  # into stance: the next touchdown needs a lift
            self._lifted[leg] = False
        self._phase[leg] = phi

    def _contact(self, foot: int, load: float, total: float) -> None:
        """Update a foot's delta (loaded) and beta (bearing) from its load and the feet's total.

        Above the foot's floor (load_threshold + h/2) its share of the total may switch either
        on or off; below the floor's lower edge (load_threshold - h/2) the foot is in the air and
        both are off; in the floor's band, and for a NaN load, nothing switches on.
        """
        out = self._out
        if load > self._on[foot]:
            share = load / total if total > 0.0 else 1.0
            if share > self._d_on:
                out.loaded[foot] = True
            elif share < self._d_off:
                out.loaded[foot] = False
            if share > self._b_on:
                out.bearing[foot] = True
            elif share < self._b_off:
                out.bearing[foot] = False
        elif load < self._off[foot]:
            out.loaded[foot] = out.bearing[foot] = False
        elif load == load and total > 0.0:
            share = load / total
            if share < self._d_off:
                out.loaded[foot] = False
            if share < self._b_off:
                out.bearing[foot] = False

    def step(self, dt: float, load_left: float, load_right: float) -> StepOutput:
        """Advance by dt seconds with the feet's loads (N; NaN keeps a foot's contact state)."""
        if not dt > 0.0:
            raise ValueError(f"dt must be a positive number of seconds, not {dt!r}")
        out = self._out
        if out.events:
            out.events.clear()
        if dt != self._dt:
            self._dt = dt
            self._E = exp(-self._alpha * dt)
            self._H = 0.5 * (1.0 + self._E)
        if self._ramping:
            self._ramp(dt)
        last = self._last
        if load_left == load_left:    # NaN (no reading) keeps a foot's last load for the total
            last[0] = load_left
        if load_right == load_right:
            last[1] = load_right
        total = last[0] + last[1]
        self._contact(0, load_left, total)
        self._contact(1, load_right, total)
        loaded, bearing = out.loaded, out.bearing
        t0 = self._time
        phase = self._phase
        if self._running:
            left, right = phase
            self._leg(0, left, right, loaded[0], bearing[0], dt, t0)
            self._leg(1, right, left, loaded[1], bearing[1], dt, t0)
        else:
            out.active[0] = out.active[1] = None
            self._move(0, phase[0], self._E, self._H)
            self._move(1, phase[1], self._E, self._H)
        self._time = out.time = t0 + dt
        out.targets[:] = self._z
        out.phases[0] = phase[0]
        out.phases[1] = phase[1]
        return out
