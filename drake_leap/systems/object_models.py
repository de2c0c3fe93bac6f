"""Object models: pure force laws of the grasped object, its catalogue, and what "stiffness" means for each.

x is the deformation along the squeeze axis (m), ẋ its rate (m/s), F the pressing force (N). Every law
is unilateral: no force while x ≤ 0, and F ≥ 0 (the object pushes the finger, never pulls it).

- ``spring``: F = K x + b ẋ with b = K·τ₀, τ₀ = 5 ms: the paper's spring with the small loss that keeps
  a sampled controller from pumping energy into the contact (see spring_object); one parameter, K.
- ``kelvin_voigt``: F = K x + c ẋ.
- ``hunt_crossley``: F = k xⁿ (1 + (3/2) α ẋ).
- ``standard_linear_solid`` (Poynting–Thomson / Zener): a spring K_r in parallel with a Maxwell arm
  (spring K_i − K_r in series with a dashpot of relaxation time τ): an instantaneous stiffness K_i, a
  relaxed one K_r ≤ K_i, and a force that relaxes with τ during a hold.
- ``burgers``: a Maxwell element (k_M, η_M) in series with a Kelvin–Voigt one (k_K, η_K): instantaneous
  stiffness k_M, delayed elasticity with retardation time η_K/k_K, and unbounded viscous flow (creep).

The linear ones (all but Hunt–Crossley) are state-space laws ṡ = A s + b x, F = c·s + d x + e ẋ; their
internal state s (dashpot displacements, m) is integrated exactly for a deformation that is linear over
a step (first-order hold), so the simulated object and the estimators' predictions agree to rounding.

The quasi-static stiffness (``quasi_static_stiffness``, what every model answers to "how stiff is it?")
is the slope F/x of the line from the origin that a test rig pressing slowly to the depth x would
record, once the rate-dependent parts have died out: K for the spring and Kelvin–Voigt, the secant
k xⁿ⁻¹ for Hunt–Crossley, the relaxed K_r for the standard linear solid, and for Burgers (which has no
equilibrium: it flows) the series stiffness k_M k_K/(k_M + k_K), the one a rig sees between the
retardation time and the far longer flow time.
"""

import math
from dataclasses import dataclass

import numpy as np

MODELS = ("spring", "kelvin_voigt", "hunt_crossley", "standard_linear_solid", "burgers")
SPRING_RETARDATION_TIME_S = 5e-3

# The parameters of each model, in order, SI units in the key.
PARAMETERS = {
    "spring": ("stiffness_n_per_m",),
    "kelvin_voigt": ("stiffness_n_per_m", "damping_n_s_per_m"),
    "hunt_crossley": ("stiffness_n_per_m_pow_n", "exponent", "damping_s_per_m"),
    "standard_linear_solid": ("relaxed_stiffness_n_per_m", "instantaneous_stiffness_n_per_m", "relaxation_time_s"),
    "burgers": ("maxwell_stiffness_n_per_m", "maxwell_viscosity_n_s_per_m", "kelvin_stiffness_n_per_m",
                "kelvin_viscosity_n_s_per_m"),
}

# The catalogue's assumptions, for every Table I object of quasi-static stiffness K (N/m). These are
# assumed figures chosen to be of the size fruit shows (viscous share of the force of a few to ten per
# cent at the press's speed, relaxation over a second, creep over tens of seconds); none is a measured
# value of the paper's objects.
REFERENCE_DEPTH_M = 5e-3        # Hunt–Crossley: k chosen so that k xⁿ⁻¹ = K at the paper's 5 mm press
KV_RETARDATION_S = 0.05         # Kelvin–Voigt: c = K·50 ms (the sponge: 100 ms, foam is more viscous)
HC_EXPONENT = 1.5               # Hertz: a sphere on a flat pad
HC_DAMPING_S_PER_M = 10.0       # α: 2.8 % more force at the cubic press's peak speed of 1.9 mm/s
SLS_INSTANTANEOUS_RATIO = 2.0   # K_i = 2 K_r, K_r = K
SLS_RELAXATION_S = 0.5          # τ: the force relaxes by e² within the paper's 1 s hold
BURGERS_MAXWELL_RATIO = 3.0     # k_M = 3 K, k_K = 1.5 K: in series, K
BURGERS_KELVIN_RATIO = 1.5
BURGERS_RETARDATION_S = 0.3     # η_K = k_K·0.3 s
BURGERS_FLOW_S = 30.0           # η_M = K·30 s: at the press force it creeps by a sixth of x in 5 s


@dataclass(frozen=True)
class ObjectModel:
    """A model name and its parameters (name → value, SI units in the key, as in ``PARAMETERS``)."""

    name: str
    parameters: dict

    def __getitem__(self, key):
        return self.parameters[key]

    @property
    def num_states(self):
        return {"standard_linear_solid": 1, "burgers": 2}.get(self.name, 0)


def catalogue(name, stiffness, soft_foam=False):
    """The catalogue's model ``name`` for an object of quasi-static stiffness ``stiffness`` (N/m, the
    paper's Table I K); ``soft_foam`` (the sponge ball) doubles the Kelvin–Voigt retardation time."""
    K = float(stiffness)
    values = {
        "spring": (K,),
        "kelvin_voigt": (K, K * KV_RETARDATION_S * (2.0 if soft_foam else 1.0)),
        "hunt_crossley": (K / REFERENCE_DEPTH_M ** (HC_EXPONENT - 1.0), HC_EXPONENT, HC_DAMPING_S_PER_M),
        "standard_linear_solid": (K, SLS_INSTANTANEOUS_RATIO * K, SLS_RELAXATION_S),
        "burgers": (BURGERS_MAXWELL_RATIO * K, BURGERS_FLOW_S * K, BURGERS_KELVIN_RATIO * K,
                    BURGERS_KELVIN_RATIO * K * BURGERS_RETARDATION_S),
    }
    if name not in values:
        raise ValueError(f"unknown object model '{name}' (known: {', '.join(MODELS)})")
    return ObjectModel(name, dict(zip(PARAMETERS[name], values[name])))


def make_model(name, stiffness, overrides=None, soft_foam=False):
    """The catalogue's model with some parameters replaced (``overrides``: name → value); checked."""
    model = catalogue(name, stiffness, soft_foam)
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(model.parameters))
    if unknown:
        raise ValueError(f"unknown parameter {unknown[0]} of the {name} model (its parameters: {', '.join(PARAMETERS[name])})")
    model = ObjectModel(name, {**model.parameters, **{k: float(v) for k, v in overrides.items()}})
    check_model(model)
    return model


def check_model(model: ObjectModel):
    """Raises ValueError naming the first bad parameter: all positive and finite (the spring's and
    Kelvin–Voigt's damping and Hunt–Crossley's α may be 0), and K_r ≤ K_i."""
    may_be_zero = {"damping_n_s_per_m", "damping_s_per_m"}
    for key, value in model.parameters.items():
        bad = not math.isfinite(value) or value < 0 or (value == 0 and key not in may_be_zero)
        if bad:
            raise ValueError(f"{model.name} parameter {key} must be {'zero or ' if key in may_be_zero else ''}positive, got {value:g}")
    if model.name == "standard_linear_solid" and model["relaxed_stiffness_n_per_m"] > model["instantaneous_stiffness_n_per_m"]:
        raise ValueError(f"standard_linear_solid: the relaxed stiffness {model['relaxed_stiffness_n_per_m']:g} N/m is above "
                         f"the instantaneous one {model['instantaneous_stiffness_n_per_m']:g} N/m")


def quasi_static_stiffness(model: ObjectModel, depth):
    """The stiffness a slow test rig would record at the deformation ``depth`` (m), N/m (module docstring)."""
    p = model.parameters
    if model.name in ("spring", "kelvin_voigt"):
        return p["stiffness_n_per_m"]
    if model.name == "hunt_crossley":
        return p["stiffness_n_per_m_pow_n"] * max(depth, 1e-9) ** (p["exponent"] - 1.0)
    if model.name == "standard_linear_solid":
        return p["relaxed_stiffness_n_per_m"]
    kM, kK = p["maxwell_stiffness_n_per_m"], p["kelvin_stiffness_n_per_m"]
    return kM * kK / (kM + kK)


def state_space(model: ObjectModel, retardation_cap=np.inf):
    """(A, b, c, d, e) of a linear model: ṡ = A s + b x, F = c·s + d x + e ẋ (Hunt–Crossley: None).
    ``retardation_cap``: the spring's damping at most this, N·s/m (critical on the finger's mass)."""
    p, n = model.parameters, model.num_states
    A, b, c = np.zeros((n, n)), np.zeros(n), np.zeros(n)
    if model.name == "spring":
        K = p["stiffness_n_per_m"]
        return A, b, c, K, min(K * SPRING_RETARDATION_TIME_S, retardation_cap)
    if model.name == "kelvin_voigt":
        return A, b, c, p["stiffness_n_per_m"], p["damping_n_s_per_m"]
    if model.name == "standard_linear_solid":
        # s: the Maxwell dashpot's displacement; the arm's force k1 (x − s), ṡ = (x − s)/τ.
        k1, tau = p["instantaneous_stiffness_n_per_m"] - p["relaxed_stiffness_n_per_m"], p["relaxation_time_s"]
        return np.array([[-1.0 / tau]]), np.array([1.0 / tau]), np.array([-k1]), p["instantaneous_stiffness_n_per_m"], 0.0
    if model.name == "burgers":
        # s = (Maxwell dashpot, Kelvin element) displacements; F = k_M (x − s₁ − s₂) through all three.
        kM, eM = p["maxwell_stiffness_n_per_m"], p["maxwell_viscosity_n_s_per_m"]
        kK, eK = p["kelvin_stiffness_n_per_m"], p["kelvin_viscosity_n_s_per_m"]
        A = np.array([[-kM / eM, -kM / eM], [-kM / eK, -(kM + kK) / eK]])
        return A, np.array([kM / eM, kM / eK]), np.array([-kM, -kM]), kM, 0.0
    return None


def expm(M):
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices, double precision)."""
    scale = max(0, int(np.ceil(np.log2(max(np.linalg.norm(M, 1), 1e-300)))) + 1)
    X = M / 2.0 ** scale
    term, result = np.eye(len(M)), np.eye(len(M))
    for k in range(1, 18):
        term = term @ X / k
        result = result + term
    for _ in range(scale):
        result = result @ result
    return result


def hold_discretization(A, b, h):
    """(Φ, Γ₀, Γ₁) with s(t+h) = Φ s(t) + Γ₀ x(t) + Γ₁ x(t+h) for x linear over the step (first-order hold)."""
    n = len(A)
    if n == 0:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0)
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n], M[n, n + 1] = A * h, b * h, 1.0
    E = expm(M)
    Phi, G, H = E[:n, :n], E[:n, n], E[:n, n + 1]  # x(t + σh) = x₀ + σ (x₁ − x₀): G for x₀, H for the slope
    return Phi, G - H, H


def hunt_crossley_force(model: ObjectModel, x, rate):
    """F = k xⁿ (1 + (3/2) α ẋ), unilateral."""
    if x <= 0.0:
        return 0.0
    p = model.parameters
    return max(0.0, p["stiffness_n_per_m_pow_n"] * x ** p["exponent"] * (1.0 + 1.5 * p["damping_s_per_m"] * rate))


def linear_force(space, s, x, rate):
    """F = c·s + d x + e ẋ of a linear model, unilateral (``space`` from ``state_space``)."""
    if x <= 0.0:
        return 0.0
    _, _, c, d, e = space
    return max(0.0, float(c @ s) + d * x + e * rate)


def stiffness_envelope(model: ObjectModel, depth=10e-3, speed=5e-3):
    """(largest tangent stiffness N/m, largest damping N·s/m) up to ``depth`` (m) and ``speed`` (m/s):
    what the explicitly applied force must stay integrable for (the plant step is chosen from it)."""
    p = model.parameters
    if model.name == "hunt_crossley":
        k, n, alpha = p["stiffness_n_per_m_pow_n"], p["exponent"], p["damping_s_per_m"]
        force = k * depth ** n
        return n * force / depth * (1.0 + 1.5 * alpha * speed), 1.5 * alpha * force
    _, _, _, d, e = state_space(model)
    return d, e
