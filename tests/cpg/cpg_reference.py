"""An independent, plain integration of the CPG's equations, to check darwind.cpg.core against.

It integrates Eq. 1 and Eq. 2 as docs/cpg.md writes them, forcing = d(A p)/dt = A dp/dphi dphi/dt +
dA/dt p summed over the primitives one by one (dA/dt is +-amplitude_ramp while an amplitude
ramps, 0 once it is there), with classical Runge-Kutta at a small step; it shares nothing with
the core but the primitive records. No phase regulation: the reference is for open-loop walking.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from darwind.cpg.conventions import JOINTS, SIDES
from darwind.cpg.primitives import PrimitiveSet, load_primitives


def shape_and_slope(shape: str, x: float, sigma: float | None) -> tuple[float, float]:
    """The unit sinusoid cos x or bell exp(-x^2/2 sigma^2) (x wrapped), and its d/dx."""
    if shape == "sinusoid":
        return math.cos(x), -math.sin(x)
    x = (x + math.pi) % (2 * math.pi) - math.pi
    value = math.exp(-x * x / (2 * sigma * sigma))
    return value, -x / (sigma * sigma) * value


def ramped(target: float, rate: float, t: float) -> tuple[float, float]:
    """An amplitude ramped from 0 towards target at rate deg/s, t after start(): value, rate."""
    if rate * t < abs(target):
        return math.copysign(rate * t, target), math.copysign(rate, target)
    return target, 0.0


def reference_run(params: Mapping[str, float], seconds: float, h: float, every: int,
                  phases: tuple[float, float], method: str = "rk4",
                  primitives: PrimitiveSet | None = None,
                  amplitude_rate: bool = True) -> list[list[float]]:
    """The CPG walking from rest (start() at t = 0), by RK4 or explicit Euler: z every `every`
    steps of h, starting with the offsets at t = 0. amplitude_rate=False leaves dA/dt p out of
    the forcing (the forcing before it was added), to show what the comparison can see."""
    primitives = primitives or load_primitives()
    offsets = [params[f"O_{j}"] for j in JOINTS]
    omega, k, alpha, rate = params["omega"], params["k"], params["alpha"], params["amplitude_ramp"]
    terms = []  # (leg, joint index, amplitude name, weight, shape, psi, sigma)
    for p in primitives.enabled:
        for leg, side in enumerate(SIDES):
            for joint, combo in p.side_weights(side).items():
                for amp, w in combo.items():
                    terms.append((leg, JOINTS.index(joint), amp, w, p.shape, p.psi, p.sigma))

    def deriv(t: float, state: list[float]) -> list[float]:
        phi = state[:2]
        rates = [omega + k * math.sin(phi[1 - i] - phi[i] + math.pi) for i in (0, 1)]
        d = rates + [-alpha * (state[2 + n] - offsets[n % 6]) for n in range(12)]
        amps = {}
        for leg, j, amp, w, shape, psi, sigma in terms:
            if amp not in amps:
                amps[amp] = ramped(params[amp], rate, t)
            value, slope = shape_and_slope(shape, phi[leg] + psi, sigma)
            a, a_rate = amps[amp] if amplitude_rate else (amps[amp][0], 0.0)
            d[2 + 6 * leg + j] += w * (a * slope * rates[leg] + a_rate * value)
        return d

    state = [phases[0], phases[1]] + offsets * 2
    samples = [state[2:]]
    steps = round(seconds / h)
    for n in range(steps):
        t = n * h
        k1 = deriv(t, state)
        if method == "euler":
            state = [s + h * d for s, d in zip(state, k1)]
            if (n + 1) % every == 0:
                samples.append(state[2:])
            continue
        k2 = deriv(t + h / 2, [s + h / 2 * d for s, d in zip(state, k1)])
        k3 = deriv(t + h / 2, [s + h / 2 * d for s, d in zip(state, k2)])
        k4 = deriv(t + h, [s + h * d for s, d in zip(state, k3)])
        state = [s + h / 6 * (a + 2 * b + 2 * c + e)
                 for s, a, b, c, e in zip(state, k1, k2, k3, k4)]
        if (n + 1) % every == 0:
            samples.append(state[2:])
    return samples
