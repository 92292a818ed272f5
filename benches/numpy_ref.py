"""The handfit filter step written plainly in numpy from DESIGN.md, for benches/compare.py.

A dense reference, not an optimised port: the model and state layout (§2–3), the
observation model h(x) with its analytic Jacobian (§4, a port of handfit-core's
measurement.rs), the sequential rank-one truncation with erf-based moments and the paper's
eigendecomposition form (§6), and handfit's single-hypothesis step with a plain Gaussian
EKF update in Joseph form (§7), with handfit's free-scale handling (observability-consistent
rows, the covariance's scale direction transported to the new mean). Without the handfit module, a numpy stand-in simulator
and the constraint presets supply the data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np
from scipy.special import erfcx, ndtr

# ---------------------------------------------------------------------------------------
# The scenario of benches/setup.rs (constants shared with compare.py)
# ---------------------------------------------------------------------------------------

SEED = 7
WARM_UP = 20
TRUE_NOISE = (1.0, 0.01, 1.0)  # position px, line angle rad, line offset px (paper §7)
FILTER_NOISE = tuple(s * math.sqrt(2.0) for s in TRUE_NOISE)  # twice the true variance
PROCESS_NOISE = (0.1, 0.001, 0.03)  # translation px, quaternion, angle rad (per frame²)
SHAPE_FLOOR = 1e-10  # px² per frame, handfit's SHAPE_VARIANCE_FLOOR
SKIP = 3.0  # c_skip
MIN_FORM_VARIANCE = 1e-24  # relative: φᵀQφ against (Σ|φᵢ|√Qᵢᵢ)², after normalising the row
MIN_VARIANCE_RATIO = 1e-12
MIN_LINE_LENGTH = 1e-9
FIVE_FINGER_SHAPE = [62, 40, 35, 66, 44, 38, 63, 41, 36, 52, 34, 28, 50, 35, 30, 80, 90, 20]
TWO_FINGER_SHAPE = [62, 40, 35, 64, 42, 37, 70, 85, 20]  # paper_hand_shape(35)

# ---------------------------------------------------------------------------------------
# Model and state layout (DESIGN.md §2–3)
# ---------------------------------------------------------------------------------------


def rab(a: float) -> np.ndarray:
    """Abduction rotation: a positive angle turns +x toward +z."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def drab(a: float) -> np.ndarray:
    """d Rab / da."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[-s, 0.0, -c], [0.0, 0.0, 0.0], [c, 0.0, -s]])


@dataclass
class Model:
    """A hand preset: knuckle fractions and rest rotations, with the state layout."""

    name: str
    bx: list[float]
    bz: list[float]
    rest: list[np.ndarray]

    @property
    def fingers(self) -> int:
        return len(self.bx)

    @property
    def m(self) -> int:  # pose dimension
        return 6 + 4 * self.fingers

    @property
    def d(self) -> int:
        return 2 * self.m + 3 * self.fingers + 3

    def theta(self, f: int, j: int) -> int:
        return 6 + 4 * f + j

    def r(self, f: int, k: int) -> int:  # k = 1..3
        return 2 * self.m + 3 * f + k - 1

    @property
    def palm_w(self) -> int:
        return 2 * self.m + 3 * self.fingers

    @property
    def palm_h(self) -> int:
        return self.palm_w + 1

    @property
    def shape_start(self) -> int:
        return 2 * self.m


TWO = Model("two_finger", [1.0, 1.0], [-0.25, 0.25], [np.eye(3), np.eye(3)])
FIVE = Model(
    "five_finger",
    [1.0, 1.0, 1.0, 1.0, 0.3],
    [-0.375, -0.125, 0.125, 0.375, -0.5],
    [np.eye(3)] * 4 + [rab(math.radians(-45.0))],
)

# ---------------------------------------------------------------------------------------
# Observation model h(x) and its analytic Jacobian (DESIGN.md §4; port of measurement.rs)
# ---------------------------------------------------------------------------------------

POSITION, ANGLE, OFFSET = 0, 1, 2


def camera(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """G = L M(q) (2×3) and dG/dq_k stacked (4×2×3)."""
    q0, q1, q2, q3 = q
    g = np.array(
        [
            [q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
            [2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1)],
        ]
    )
    dg = 2.0 * np.array(
        [
            [[q0, -q3, q2], [q3, q0, -q1]],
            [[q1, q2, q3], [q2, -q1, -q0]],
            [[-q2, q1, q0], [q1, q2, q3]],
            [[-q3, -q0, q1], [q0, -q3, q2]],
        ]
    )
    return g, dg


def line(pa, ja, pb, jb) -> Optional[tuple[float, float, np.ndarray, np.ndarray]]:
    """(α, ρ) of the directed line a → b (ρ through b) with their gradient rows."""
    z = pb - pa
    n2 = z @ z
    n = math.sqrt(n2)
    if not n > MIN_LINE_LENGTH:
        return None
    dz = jb - ja
    alpha = math.atan2(z[1], z[0])
    dalpha = (dz[1] * z[0] - dz[0] * z[1]) / n2
    cr = z[1] * pb[0] - z[0] * pb[1]
    dcr = dz[1] * pb[0] + jb[0] * z[1] - dz[0] * pb[1] - jb[1] * z[0]
    zdz = dz[0] * z[0] + dz[1] * z[1]
    return alpha, cr / n, dalpha, dcr / n - zdz * (cr / (n2 * n))


def linearize(model: Model, x: np.ndarray, obs: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Observed values y, predictions h(x), dense Jacobian H and entry kinds, in handfit's order.

    ``obs`` holds ``wrist`` (2,), ``joints`` (F, 4, 2), ``axes`` (F, 4, 2), ``palm_lines``
    (2, 2), NaN where missing.
    """
    d = model.d
    g, dg = camera(x[2:6])
    t = x[0:2]
    ys, hs, rows, kinds = [], [], [], []

    def point_jac(p3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        jac = np.zeros((2, d))
        jac[0, 0] = jac[1, 1] = 1.0
        jac[:, 2:6] = (dg @ p3).T
        return g @ p3 + t, jac

    def push(y, h, row, kind):
        ys.append(y)
        hs.append(h)
        rows.append(row)
        kinds.append(kind)

    def push_line(o, lin):
        alpha, rho, dalpha, drho = lin
        push(o[0], alpha, dalpha, ANGLE)
        push(o[1], rho, drho, OFFSET)

    if not np.isnan(obs["wrist"][0]):
        jac = np.zeros((2, d))
        jac[0, 0] = jac[1, 1] = 1.0
        push(obs["wrist"][0], t[0], jac[0], POSITION)
        push(obs["wrist"][1], t[1], jac[1], POSITION)
    w, hp = x[model.palm_w], x[model.palm_h]
    t_jac = np.zeros((2, d))
    t_jac[0, 0] = t_jac[1, 1] = 1.0
    for f in range(model.fingers):
        joints, axes = obs["joints"][f], obs["axes"][f]
        if np.isnan(joints[:, 0]).all() and np.isnan(axes[:, 0]).all():
            continue
        a = x[model.theta(f, 0)]
        c = model.rest[f] @ rab(a)
        gc, gdc = g @ c, g @ (model.rest[f] @ drab(a))
        base = np.array([model.bx[f] * hp, 0.0, model.bz[f] * w])
        phi = np.cumsum(x[model.theta(f, 1) : model.theta(f, 3) + 1])
        cos_k = np.stack([np.cos(phi), np.sin(phi), np.zeros(3)], axis=1)
        sin_k = np.stack([-np.sin(phi), np.cos(phi), np.zeros(3)], axis=1)
        r = x[model.r(f, 1) : model.r(f, 3) + 1]
        col_w = g @ np.array([0.0, 0.0, model.bz[f]])
        col_h = g @ np.array([model.bx[f], 0.0, 0.0])
        pts, jacs = [], []
        dvec = np.zeros(3)
        for j in range(4):
            if j > 0:
                dvec = dvec + r[j - 1] * cos_k[j - 1]
            p, jac = point_jac(base + c @ dvec)
            jac[:, model.theta(f, 0)] = gdc @ dvec
            for k in range(1, j + 1):
                jac[:, model.theta(f, k)] = gc @ (r[k - 1 : j, None] * sin_k[k - 1 : j]).sum(axis=0)
                jac[:, model.r(f, k)] = gc @ cos_k[k - 1]
            jac[:, model.palm_w] = col_w
            jac[:, model.palm_h] = col_h
            pts.append(p)
            jacs.append(jac)
        for j in range(4):
            if not np.isnan(joints[j, 0]):
                push(joints[j, 0], pts[j][0], jacs[j][0], POSITION)
                push(joints[j, 1], pts[j][1], jacs[j][1], POSITION)
        for j in range(4):
            if not np.isnan(axes[j, 0]):
                pa, ja = (t, t_jac) if j == 0 else (pts[j - 1], jacs[j - 1])
                lin = line(pa, ja, pts[j], jacs[j])
                if lin is not None:
                    push_line(axes[j], lin)
    for e in range(2):
        o = obs["palm_lines"][e]
        if np.isnan(o[0]):
            continue
        side = -0.5 if e == 0 else 0.5
        col_w = g @ np.array([0.0, 0.0, side])
        pa, ja = point_jac(np.array([0.0, 0.0, side * w]))
        pb, jb = point_jac(np.array([hp, 0.0, side * w]))
        ja[:, model.palm_w] = col_w
        jb[:, model.palm_w] = col_w
        jb[:, model.palm_h] = g @ np.array([1.0, 0.0, 0.0])
        lin = line(pa, ja, pb, jb)
        if lin is not None:
            push_line(o, lin)
    return np.array(ys), np.array(hs), np.array(rows).reshape(len(rows), d), np.array(kinds, dtype=int)


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles to (−π, π]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


# ---------------------------------------------------------------------------------------
# Truncation (DESIGN.md §6)
# ---------------------------------------------------------------------------------------

INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def truncnorm_moments(a: float, b: float) -> tuple[float, float]:
    """Mean and variance of the standard normal truncated to [a, b] (±inf allowed).

    Mirrored so that the interval's centre is ≤ 0; a lower-tail interval uses erfcx, so
    the mass ratio does not cancel. Accurate to about 1e-10 relative up to |a|, |b| ≈ 30
    (handfit's truncnorm is exact to near machine precision across the range).
    """
    if a > -b:
        mean, var = truncnorm_moments(-b, -a)
        return -mean, var
    if b < 0.0:  # both bounds in the lower tail: factor exp(−b²/2) out of every term
        u, w = -b, -a
        ratio = 0.0 if math.isinf(w) else math.exp(0.5 * (u * u - w * w))
        far = 0.0 if math.isinf(w) else ratio * erfcx(w / math.sqrt(2.0))
        pb = INV_SQRT_2PI / (0.5 * (erfcx(u / math.sqrt(2.0)) - far))
        pa = ratio * pb
    else:
        z = ndtr(b) - ndtr(a)
        pa = 0.0 if math.isinf(a) else math.exp(-0.5 * a * a) * INV_SQRT_2PI / z
        pb = 0.0 if math.isinf(b) else math.exp(-0.5 * b * b) * INV_SQRT_2PI / z
    mean = pa - pb
    apa = 0.0 if math.isinf(a) else a * pa
    bpb = 0.0 if math.isinf(b) else b * pb
    return mean, 1.0 + apa - bpb - mean * mean


@dataclass
class ConstraintArrays:
    """Dense constraints l ≤ φᵀx ≤ u (rows of phi), in handfit's order."""

    phi: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def subset(self, keep: np.ndarray) -> "ConstraintArrays":
        return ConstraintArrays(self.phi[keep], self.lower[keep], self.upper[keep])


def normalised_row(f: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, float, float]:
    """The row and its bounds divided by the power of two at or below the row's largest
    coefficient (DESIGN.md §6): exact, so an ordinary row keeps every bit, and φᵀQφ and the
    bounds neither over- nor underflow for rows scaled by 1e±150."""
    top = float(np.max(np.abs(f)))
    if not (top > 0.0 and math.isfinite(top)):
        return f, lo, hi
    k = math.ldexp(1.0, math.frexp(top)[1] - 1)  # top = m 2^e, m in [0.5, 1): k = 2^(e-1)
    return f / k, lo / k, hi / k


def known_exactly(f: np.ndarray, var: float, p: np.ndarray) -> bool:
    """The form's variance is rounding residue only, relative to the row and Q's scale
    (DESIGN.md §6: φᵀQφ ≤ 1e-24 (Σ|φᵢ|√Qᵢᵢ)²), not below an absolute floor."""
    spread = float(np.abs(f) @ np.sqrt(np.maximum(np.diag(p), 0.0)))
    return var <= MIN_FORM_VARIANCE * spread * spread


def truncate(x, p, cons: ConstraintArrays, violated_only: bool = False):
    """Sequential rank-one truncation: g = Qφ/σ, q ← q + νg, Q ← Q − (1 − v) g gᵀ, each row
    normalised first (scale free, as handfit's)."""
    x, p = x.copy(), p.copy()
    for f, lo, hi in zip(cons.phi, cons.lower, cons.upper):
        f, lo, hi = normalised_row(f, lo, hi)
        pf = p @ f
        var = f @ pf
        if known_exactly(f, var, p):
            continue
        s = math.sqrt(var)
        v = f @ x
        a, b = (lo - v) / s, (hi - v) / s
        if a < -SKIP and b > SKIP:
            continue
        if violated_only and a <= 0.0 and b >= 0.0:
            continue
        nu, vr = truncnorm_moments(a, b)
        g = pf / s
        x += nu * g
        p -= (1.0 - max(vr, MIN_VARIANCE_RATIO)) * np.outer(g, g)
    return x, p


def truncate_eigen(x, p, cons: ConstraintArrays):
    """The paper's eigendecomposition form (eq. 19–27), one constraint at a time."""
    d = len(x)
    for f, lo, hi in zip(cons.phi, cons.lower, cons.upper):
        f, lo, hi = normalised_row(f, lo, hi)
        var = f @ p @ f
        if known_exactly(f, var, p):
            continue
        s = math.sqrt(var)
        v = f @ x
        a, b = (lo - v) / s, (hi - v) / s
        if a < -SKIP and b > SKIP:
            continue
        nu, vr = truncnorm_moments(a, b)
        w, t = np.linalg.eigh(p)  # Q = T W Tᵀ
        w_half = np.sqrt(np.maximum(w, 0.0))
        u = w_half * (t.T @ f)  # |u| = σ
        hv = u / np.linalg.norm(u)
        hv[0] -= 1.0
        refl = np.eye(d)
        hn = hv @ hv
        if hn > 1e-300:
            refl -= np.outer(hv, hv) * (2.0 / hn)  # R u/σ = e₁
        bmat = t @ np.diag(w_half) @ refl.T
        mu = np.zeros(d)
        mu[0] = nu
        sdiag = np.eye(d)
        sdiag[0, 0] = max(vr, MIN_VARIANCE_RATIO)
        x = bmat @ mu + x
        p = bmat @ sdiag @ bmat.T
    return x, p


# ---------------------------------------------------------------------------------------
# The filter step in plain numpy (DESIGN.md §3, §6, §7)
# ---------------------------------------------------------------------------------------


def dynamics(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """A = [[I, I, 0], [0, I, 0], [0, 0, I]] and U (white acceleration per pose coordinate)."""
    d, m = model.d, model.m
    a = np.eye(d)
    a[:m, m : 2 * m] = np.eye(m)
    u = np.zeros((d, d))
    for i in range(m):
        sigma = PROCESS_NOISE[0] if i < 2 else PROCESS_NOISE[1] if i < 6 else PROCESS_NOISE[2]
        s2 = sigma * sigma
        u[i, i] += 0.25 * s2
        u[i, i + m] += 0.5 * s2
        u[i + m, i] += 0.5 * s2
        u[i + m, i + m] += s2
    for i in range(2 * m, d):
        u[i, i] += SHAPE_FLOOR
    return a, u


@dataclass
class NumpyFilter:
    """handfit's single-hypothesis step (free scale, plain Gaussian EKF update), in numpy.

    As in handfit, constraints on pose (dynamic) cut the prediction every frame; the
    shape-only (static) constraints pull a violating mean back, give the linearisation
    point, and are applied once to the reported belief (so they do not compound).
    """

    model: Model
    cons: ConstraintArrays
    x: np.ndarray
    p: np.ndarray
    a: np.ndarray = field(init=False)
    u: np.ndarray = field(init=False)
    dynamic: ConstraintArrays = field(init=False)
    static: ConstraintArrays = field(init=False)

    def __post_init__(self) -> None:
        self.a, self.u = dynamics(self.model)
        shape_only = np.array([np.all(np.nonzero(f)[0] >= self.model.shape_start) for f in self.cons.phi])
        self.dynamic, self.static = self.cons.subset(~shape_only), self.cons.subset(shape_only)

    def copy(self) -> "NumpyFilter":
        return NumpyFilter(self.model, self.cons, self.x.copy(), self.p.copy())

    def predict(self) -> None:
        self.x = self.a @ self.x
        self.p = self.a @ self.p @ self.a.T + self.u

    def truncate(self) -> None:
        self.x, self.p = truncate(self.x, self.p, self.dynamic)
        self.x, self.p = truncate(self.x, self.p, self.static, violated_only=True)

    def scale_null(self, x: np.ndarray) -> np.ndarray:
        """N(x) = (q/2, q̇/2, −r, −palm): the direction along which h is exactly unchanged."""
        m, q = self.model.m, slice(2, 6)
        n = np.zeros_like(x)
        n[q] = 0.5 * x[q]
        n[m + 2 : m + 6] = 0.5 * x[m + 2 : m + 6]
        n[self.model.shape_start :] = -x[self.model.shape_start :]
        return n

    def update(self, obs: dict) -> None:
        x_lin, _ = truncate(self.x, self.p, self.static)
        y, h, hmat, kind = linearize(self.model, x_lin, obs)
        # Free scale (docs/findings/consistency.md, "The scale symmetry"): each row is changed on
        # its own support (entries above 1e-12 of its largest), by the least amount, to annihilate the prior mean's
        # symmetry direction N(x⁻)…
        null = self.scale_null(self.x)
        for row in hmat:
            n_s = np.where(np.abs(row) > 1e-12 * np.abs(row).max(), null, 0.0)
            n2 = n_s @ n_s
            if n2 > 0.0:
                row -= (row @ null) / n2 * n_s
        r = np.array(FILTER_NOISE)[kind] ** 2
        innov = y - h - hmat @ (self.x - x_lin)
        innov[kind == ANGLE] = wrap(innov[kind == ANGLE])
        pht = self.p @ hmat.T
        s = hmat @ pht + np.diag(r)
        k = np.linalg.solve(s, pht.T).T
        x_prior = self.x
        self.x = self.x + k @ innov
        ikh = np.eye(self.model.d) - k @ hmat
        p = ikh @ self.p @ ikh.T + (k * r) @ k.T  # Joseph form
        # …and the covariance's unobservable direction moves from N(x⁻) to N(x⁺):
        # P ← T P Tᵀ, T = I + (N(x⁺) − N(x⁻)) nᵀ, n = 2q⁻/|q⁻|² on q.
        dual = np.zeros_like(x_prior)
        dual[2:6] = 2.0 * x_prior[2:6] / (x_prior[2:6] @ x_prior[2:6])
        t = np.eye(self.model.d) + np.outer(self.scale_null(self.x) - self.scale_null(x_prior), dual)
        p = t @ p @ t.T
        self.p = 0.5 * (p + p.T)

    def step(self, obs: dict) -> None:
        self.predict()
        self.truncate()
        self.update(obs)

    def reported(self) -> tuple[np.ndarray, np.ndarray]:
        return truncate(self.x, self.p, self.static)


# ---------------------------------------------------------------------------------------
# Data
# ---------------------------------------------------------------------------------------


@dataclass
class Case:
    """One preset's data: prior, observations (numpy dicts and handfit records), constraints."""

    model: Model
    cons: ConstraintArrays
    mean: np.ndarray
    cov: np.ndarray
    obs: list[dict]
    hf_obs: list = field(default_factory=list)  # handfit.Observation records, when handfit is present
    hf_model: Any = None  # handfit.HandModel
    hf_cons: Any = None  # handfit.Constraints


# Without handfit: a numpy stand-in for the simulator and the constraint presets.


def project(model: Model, x: np.ndarray) -> dict:
    """Every entry of the noise-free observation of x (numpy port of handfit's project)."""
    nan = np.full((model.fingers, 4, 2), np.nan)
    full = {"wrist": np.zeros(2), "joints": nan.copy(), "axes": nan.copy(), "palm_lines": np.zeros((2, 2))}
    every = np.zeros((model.fingers, 4, 2))
    probe = {"wrist": np.zeros(2), "joints": every, "axes": every, "palm_lines": np.zeros((2, 2))}
    _, h, _, _ = linearize(model, x, probe)
    it = iter(h)
    full["wrist"] = np.array([next(it), next(it)])
    for f in range(model.fingers):
        for j in range(4):
            full["joints"][f, j] = [next(it), next(it)]
        for j in range(4):
            full["axes"][f, j] = [next(it), next(it)]
    for e in range(2):
        full["palm_lines"][e] = [next(it), next(it)]
    return full


def preset_constraints(model: Model) -> ConstraintArrays:
    """Table 1 (two fingers) or the five-finger default, as dense arrays (handfit's order)."""
    rows: list[tuple[dict, float, float]] = []
    deg = math.radians

    def bound(i, lo, hi):
        rows.append(({i: 1.0}, lo, hi))

    def diff(i, j, lo, hi):
        rows.append(({i: 1.0, j: -1.0}, lo, hi))

    th, r = model.theta, model.r
    if model.fingers == 2:
        for f in range(2):
            diff(th(f, 2), th(f, 3), -deg(10), deg(10))
        bound(th(0, 0), -deg(20), 0.0)
        bound(th(1, 0), 0.0, deg(20))
        for f in range(2):
            for j in (1, 2, 3):
                bound(th(f, j), 0.0, deg(90))
        diff(th(0, 1), th(1, 1), -deg(35), deg(35))
        for f in range(2):
            diff(r(f, 1), r(f, 2), 0.0, 30.0)
            diff(r(f, 2), r(f, 3), -10.0, 10.0)
            bound(r(f, 1), 55.0, 70.0)
            bound(r(f, 2), 30.0, 50.0)
            bound(r(f, 3), 25.0, 50.0)
        for k in (1, 2, 3):
            diff(r(0, k), r(1, k), -5.0, 5.0)
    else:
        for f in range(5):
            thumb = f == 4
            ab = 30.0 if thumb else 20.0
            bound(th(f, 0), -deg(ab), deg(ab))
            for j in (1, 2, 3):
                bound(th(f, j), 0.0, deg(90))
            r1 = (35.0, 65.0) if thumb else (40.0, 70.0)
            bound(r(f, 1), *r1)
            bound(r(f, 2), 25.0, 50.0)
            bound(r(f, 3), 20.0, 45.0)
            if not thumb:
                diff(th(f, 2), th(f, 3), -deg(10), deg(10))
                diff(r(f, 1), r(f, 2), 0.0, 30.0)
                diff(r(f, 2), r(f, 3), -10.0, 10.0)
        for f in range(3):
            for k in (1, 2, 3):
                diff(r(f, k), r(f + 1, k), -12.0, 12.0)
    pw = model.palm_w
    for i, (lo, hi) in zip((pw, pw + 1, pw + 2), ((40.0, 120.0), (50.0, 130.0), (10.0, 40.0))):
        bound(i, lo, hi)
    phi = np.zeros((len(rows), model.d))
    for k, (terms, _, _) in enumerate(rows):
        for i, a in terms.items():
            phi[k, i] = a
    return ConstraintArrays(phi, np.array([lo for _, lo, _ in rows]), np.array([hi for _, _, hi in rows]))


def case_from_numpy(model: Model, frames: int) -> Case:
    """A smooth synthetic motion inside the constraints, observed with the paper's entries."""
    rng = np.random.default_rng(SEED)
    cons = preset_constraints(model)
    shape = np.array(TWO_FINGER_SHAPE if model.fingers == 2 else FIVE_FINGER_SHAPE, float)
    phase = rng.uniform(0, 2 * np.pi, model.m)
    period = rng.uniform(30, 60, model.m)

    def pose(k: float) -> np.ndarray:
        s = np.sin(2 * np.pi * k / period + phase)
        x = np.zeros(model.m)
        x[0:2] = [110.0, 120.0] + 15.0 * s[0:2]
        half = math.radians(20.0) + 0.2 * s[2]
        q = np.array([math.cos(half), math.sin(half), 0.05 * s[3], 0.05 * s[4]])
        x[2:6] = q / np.linalg.norm(q)
        for f in range(model.fingers):
            x[model.theta(f, 0)] = math.radians(-10.0 if f == 0 else 10.0) * (0.5 + 0.4 * s[model.theta(f, 0)])
            for j in (1, 2, 3):
                x[model.theta(f, j)] = math.radians(30.0) * (1.0 + 0.5 * s[model.theta(f, 1)])
        return x

    observed = []
    for k in range(frames):
        x = np.concatenate([pose(k), pose(k + 1) - pose(k), shape])
        full = project(model, x)
        o = {}
        o["wrist"] = full["wrist"] + rng.normal(0, TRUE_NOISE[0], 2)
        o["joints"] = np.full_like(full["joints"], np.nan)
        o["joints"][:, 3] = full["joints"][:, 3] + rng.normal(0, TRUE_NOISE[0], (model.fingers, 2))
        o["axes"] = np.full_like(full["axes"], np.nan)
        line_noise = rng.normal(0, 1, (model.fingers, 3, 2)) * [TRUE_NOISE[1], TRUE_NOISE[2]]
        o["axes"][:, 1:] = full["axes"][:, 1:] + line_noise
        o["palm_lines"] = full["palm_lines"] + rng.normal(0, 1, (2, 2)) * [TRUE_NOISE[1], TRUE_NOISE[2]]
        observed.append(o)
    x0 = np.concatenate([pose(0), pose(1) - pose(0), shape])
    var = np.zeros(model.d)
    group = np.arange(model.m)  # RoughPrior's stds: translation, quaternion, angle (and their velocities)
    var[: model.m] = np.where(group < 2, 3.0**2, np.where(group < 6, 0.03**2, math.radians(5) ** 2))
    var[model.m : 2 * model.m] = np.where(group < 2, 1.0, np.where(group < 6, 0.005**2, math.radians(2) ** 2))
    mean = x0.copy()
    for i in range(model.shape_start, model.d):  # shape at the centre of its bounds, std = range / 4
        rows = [k for k in range(len(cons.lower)) if np.count_nonzero(cons.phi[k]) == 1 and cons.phi[k, i] == 1.0]
        lo, hi = max(cons.lower[k] for k in rows), min(cons.upper[k] for k in rows)
        mean[i], var[i] = 0.5 * (lo + hi), ((hi - lo) / 4.0) ** 2
    return Case(model, cons, mean, np.diag(var), observed)
