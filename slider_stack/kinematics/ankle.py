"""Ankle parallel linkage: foot (roll, pitch) <-> the two crank angles (psi_minus, psi_plus), exactly.

Linkage coordinates (the facts' convention, independent of the robot's joint signs): the foot rotates by
R = Rx(-roll) @ Ry(-pitch) about the ankle centre; crank tip B = A + l_crank (cos psi, 0, -sin psi); the rod closes
the loop |B - C| = l_rod with C = R C0. A motor pair is always ordered (minus, plus): the crank whose pivot sits at
y < 0 first ("motor 1" of the facts), then the one at y > 0. `slider_stack.kinematics.transmission` maps these to
the description's joints and motors.

- IK: closed form psi = atan2(b, a) - acos(c / hypot(a, b)), the branch through the neutral pose (psi0 = 0.1808).
- Jacobian d psi / d (roll, pitch): analytic, by implicit differentiation of a cos psi + b sin psi = c.
- FK: Newton's method on the two loop-closure equations at the given cranks, with their analytic Jacobian;
  warm-started (or from a start polynomial fitted once per linkage), step tolerance, iteration cap, and a final
  check that the pose is on the neutral branch; anything else raises AnkleFKNotConverged.
- Every function has a batch form (numpy, any leading shape) and a scalar form (plain floats, for the 100 Hz loop).
- `slider_stack.bench._report_fk` keeps the report's fixed-gain 10-step iteration as the benchmark's baseline.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from slider_stack.robot.description import AnkleLinkage

Array = npt.NDArray[np.float64]
Pair = tuple[float, float]

FK_TOL = 1e-7  # rad: Newton stops once a step is this small; the error left after it is ~ step^2 (< 1e-13)
FK_MAX_ITER = 20
_QUARTER_TURN = 0.5 * math.pi  # an FK answer beyond this is the right loop closure but not a foot pose


class UnreachableAnklePose(ValueError):
    """The requested foot roll/pitch cannot be reached by the linkage (or is not finite)."""


class AnkleFKNotConverged(UnreachableAnklePose):
    """Forward kinematics found no foot pose for these crank angles within the iteration cap."""


@dataclass(frozen=True)
class _Geom:
    """Per-crank constants (mm) of one linkage, precomputed for the scalar path."""

    ax: float
    ay: float  # |A_y|, mirrored per crank
    az: float
    cx: float
    cy: float  # |C0_y|
    cz: float
    l_crank: float
    k: float  # |A|^2 + |C0|^2 + l_crank^2 - l_rod^2, the constant part of 2 l_crank c


@lru_cache(maxsize=32)
def _geom(link: AnkleLinkage) -> _Geom:
    ax, ay, az = link.crank_pivot_mm
    cx, cy, cz = link.rod_foot_mm
    k = ax * ax + ay * ay + az * az + cx * cx + cy * cy + cz * cz + link.crank_mm**2 - link.rod_mm**2
    return _Geom(ax, abs(ay), az, cx, abs(cy), cz, link.crank_mm, k)


def _check_finite(name: str, *values: npt.ArrayLike) -> None:
    for v in values:
        bad = ~np.isfinite(v)
        if np.any(bad):
            first = np.asarray(v)[bad].flat[0] if np.ndim(v) else v
            raise UnreachableAnklePose(f"{name} inputs must be finite, got {int(np.sum(bad))} NaN/inf (e.g. {first})")


# ------------------------------------------------------------------------------------------------ batch (numpy)


def _crank_psi_jac(g: _Geom, trig: tuple[Array, Array, Array, Array], y_sign: int, with_jac: bool) -> tuple[Array, ...]:
    """psi (neutral branch), s = sqrt(h^2 - c^2) (NaN where the loop cannot close) and dpsi/d(roll, pitch)."""
    cr, sr, cp, sp = trig
    ay, cy = y_sign * g.ay, y_sign * g.cy
    u = sp * g.cx + cp * g.cz
    px = cp * g.cx - sp * g.cz  # C = R C0 = (px, py, pz)
    py = sr * u + cr * cy
    pz = cr * u - sr * cy
    a = px - g.ax
    b = g.az - pz
    c = (g.k - 2.0 * (px * g.ax + py * ay + pz * g.az)) / (2.0 * g.l_crank)
    with np.errstate(invalid="ignore"):
        s = np.sqrt(a * a + b * b - c * c)
    # psi = atan2(b, a) - acos(c / h): one atan2 of (h^2 sin psi, h^2 cos psi)
    hs, hc = b * c - a * s, a * c + b * s
    psi = np.arctan2(hs, hc)
    if not with_jac:
        return psi, s
    # g(psi, q) = a cos psi + b sin psi - c = 0 and dg/dpsi = s  =>  dpsi/dq = -(dg/dq) / s;
    # dC/droll = (0, pz, -py), dC/dpitch = (-u, sr px, cr px)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_h2s = 1.0 / ((a * a + b * b) * s)
    c_r = (py * g.az - pz * ay) / g.l_crank
    c_p = (u * g.ax - (sr * ay + cr * g.az) * px) / g.l_crank
    j_r = (c_r * (a * a + b * b) - py * hs) * inv_h2s
    j_p = (c_p * (a * a + b * b) + u * hc + cr * px * hs) * inv_h2s
    return psi, s, j_r, j_p


def _trig(roll: Array, pitch: Array) -> tuple[Array, Array, Array, Array]:
    return np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)


def ankle_ik(link: AnkleLinkage, roll: npt.ArrayLike, pitch: npt.ArrayLike, y_sign: int) -> Array:
    """Crank angle psi (rad) of the crank at y = y_sign * |A_y|, for foot roll/pitch (rad, linkage coords); any shape.

    Raises UnreachableAnklePose where the rod cannot close the loop or an input is not finite.
    """
    roll = np.asarray(roll, dtype=float)
    pitch = np.asarray(pitch, dtype=float)
    _check_finite("ankle IK", roll, pitch)
    psi, s = _crank_psi_jac(_geom(link), _trig(roll, pitch), y_sign, False)
    _raise_unreachable(~(s > 0), roll, pitch)
    return psi


def _raise_unreachable(bad: Array, roll: Array, pitch: Array) -> None:
    if np.any(bad):
        r = np.broadcast_to(roll, bad.shape)[bad].flat[0]
        p = np.broadcast_to(pitch, bad.shape)[bad].flat[0]
        raise UnreachableAnklePose(
            f"ankle pose outside the linkage's reach at {int(np.sum(bad))} point(s), e.g. roll={r:.4f} pitch={p:.4f}"
        )


def ankle_ik_jacobian(link: AnkleLinkage, roll: npt.ArrayLike, pitch: npt.ArrayLike) -> tuple[Array, Array]:
    """Both crank angles (..., 2) [minus, plus] and d psi / d[roll, pitch] (..., 2, 2), analytic; linkage coords.

    Raises UnreachableAnklePose outside the reach or for non-finite input.
    """
    roll = np.asarray(roll, dtype=float)
    pitch = np.asarray(pitch, dtype=float)
    _check_finite("ankle IK", roll, pitch)
    pm, sm, jmr, jmp, pp, sp, jpr, jpp = _ik_jac_raw(_geom(link), roll, pitch)
    _raise_unreachable(~((sm > 0) & (sp > 0)), roll, pitch)
    psi = np.stack([pm, pp], -1)
    jac = np.stack([np.stack([jmr, jmp], -1), np.stack([jpr, jpp], -1)], -2)
    return psi, jac


def _ik_jac_raw(g: _Geom, roll: Array, pitch: Array) -> tuple[Array, ...]:
    """psi, s, dpsi/droll, dpsi/dpitch of the minus crank, then of the plus crank (no checks)."""
    trig = _trig(roll, pitch)
    return (*_crank_psi_jac(g, trig, -1, True), *_crank_psi_jac(g, trig, 1, True))


def reachable(link: AnkleLinkage, roll: npt.ArrayLike, pitch: npt.ArrayLike, motor_limits: bool = True) -> Array:
    """Bool mask (broadcast shape): the loop closes and (with ``motor_limits``) both cranks lie within their limits."""
    roll = np.asarray(roll, dtype=float)
    pitch = np.asarray(pitch, dtype=float)
    pm, sm, pp, sp = (v for i, v in enumerate(_ik_jac_raw(_geom(link), roll, pitch)) if i % 4 < 2)
    with np.errstate(invalid="ignore"):
        ok = (sm > 0) & (sp > 0)
        if motor_limits:
            lo, hi = link.motor_limits
            ok &= (pm >= lo) & (pm <= hi) & (pp >= lo) & (pp <= hi)
    return ok


def workspace_grid(link: AnkleLinkage, n: int = 201, margin: float = 0.0) -> Array:
    """Reachable foot poses (k, 2) [roll, pitch] (rad, linkage coords) on an n x n grid over the reachable box.

    ``margin`` (rad) shrinks the motor limits, e.g. to keep finite-difference probes inside.
    """
    lo, hi = link.motor_limits
    shrunk = dataclasses.replace(link, motor_limits=(lo + margin, hi - margin))
    box = np.linspace(-1.0, 1.0, 801)
    coarse_r, coarse_p = np.meshgrid(box, box, indexing="ij")
    ok = reachable(shrunk, coarse_r, coarse_p)
    step = box[1] - box[0]
    r_lo, r_hi = coarse_r[ok].min() - step, coarse_r[ok].max() + step
    p_lo, p_hi = coarse_p[ok].min() - step, coarse_p[ok].max() + step
    grid_r, grid_p = np.meshgrid(np.linspace(r_lo, r_hi, n), np.linspace(p_lo, p_hi, n), indexing="ij")
    keep = reachable(shrunk, grid_r, grid_p)
    return np.stack([grid_r[keep], grid_p[keep]], -1)


def ankle_fk(
    link: AnkleLinkage,
    psi: npt.ArrayLike,
    guess: npt.ArrayLike | None = None,
    tol: float = FK_TOL,
    max_iter: int = FK_MAX_ITER,
) -> Array:
    """Foot [roll, pitch] (..., 2) (rad, linkage coords) for crank angles psi (..., 2) [minus, plus], by Newton.

    ``guess`` (..., 2) warm-starts it (default: a start point fitted once per linkage, ~1e-4 rad off). Raises
    AnkleFKNotConverged naming the failing entries when any has not converged within ``max_iter`` or landed on the
    other assembly branch; UnreachableAnklePose for non-finite input.
    """
    psi = np.asarray(psi, dtype=float)
    if psi.shape[-1:] != (2,):
        raise ValueError(f"psi must have shape (..., 2) [minus, plus], got {psi.shape}")
    _check_finite("ankle FK", psi)
    g = _geom(link)
    flat_psi = psi.reshape(-1, 2)
    if guess is not None:
        flat_guess = np.array(np.broadcast_to(guess, psi.shape), dtype=float).reshape(-1, 2)
        _check_finite("ankle FK guess", flat_guess)
    out = np.empty_like(flat_psi)
    chunk = 4096  # keeps the working arrays in cache
    for lo in range(0, len(flat_psi), chunk):
        hi = lo + chunk
        start = _fk_start(link, flat_psi[lo:hi]) if guess is None else flat_guess[lo:hi]
        out[lo:hi] = _newton(g, flat_psi[lo:hi], start, tol, max_iter, lo)
    return out.reshape(psi.shape)


def _constraint(
    g: _Geom, trig: tuple[Array, Array, Array, Array], cos_t: Array, sin_t: Array, y_sign: int
) -> tuple[Array, Array, Array, Array]:
    """Loop closure F = a cos psi + b sin psi - c (mm) at given cranks, dF/droll, dF/dpitch, dF/dpsi (> 0: our branch).

    No sqrt or atan2: defined for every pose, so a Newton step cannot leave its domain.
    """
    cr, sr, cp, sp = trig
    ay, cy = y_sign * g.ay, y_sign * g.cy
    u = sp * g.cx + cp * g.cz
    px = cp * g.cx - sp * g.cz
    py = sr * u + cr * cy
    pz = cr * u - sr * cy
    a = px - g.ax
    b = g.az - pz
    c = (g.k - 2.0 * (px * g.ax + py * ay + pz * g.az)) / (2.0 * g.l_crank)
    c_r = (py * g.az - pz * ay) / g.l_crank
    c_p = (u * g.ax - (sr * ay + cr * g.az) * px) / g.l_crank
    f = a * cos_t + b * sin_t - c
    f_r = py * sin_t - c_r
    f_p = -u * cos_t - cr * px * sin_t - c_p
    return f, f_r, f_p, b * cos_t - a * sin_t


def _newton(g: _Geom, psi: Array, q: Array, tol: float, max_iter: int, offset: int) -> Array:
    """Newton on the loop-closure residuals of the (n, 2) block at the target cranks; checks the branch at the end."""
    roll, pitch = q[:, 0].copy(), q[:, 1].copy()
    cm, sm, cp_, sp_ = np.cos(psi[:, 0]), np.sin(psi[:, 0]), np.cos(psi[:, 1]), np.sin(psi[:, 1])
    idx = np.arange(len(psi))  # the entries still iterating; the arrays above are compacted to them
    out = np.empty_like(q)
    ok = np.empty(len(psi), dtype=bool)
    for _ in range(max_iter):
        trig = _trig(roll, pitch)
        f_m, fm_r, fm_p, branch_m = _constraint(g, trig, cm, sm, -1)
        f_p, fp_r, fp_p, branch_p = _constraint(g, trig, cp_, sp_, 1)
        inv_det = 1.0 / (fm_r * fp_p - fm_p * fp_r)
        dr = (fp_p * f_m - fm_p * f_p) * inv_det
        dp = (fm_r * f_p - fp_r * f_m) * inv_det
        roll -= dr
        pitch -= dp
        done = np.maximum(np.abs(dr), np.abs(dp)) <= tol
        if done.any():
            # a converged pose must put both cranks on the neutral branch (dF/dpsi > 0, sign taken a step before)
            # and be a foot pose at all (within a quarter turn, not the same pose a turn away)
            good = (branch_m > 0) & (branch_p > 0) & (np.maximum(np.abs(roll), np.abs(pitch)) < _QUARTER_TURN)
            out[idx[done], 0], out[idx[done], 1], ok[idx[done]] = roll[done], pitch[done], good[done]
            if done.all():
                idx = idx[:0]
                break
            keep = ~done
            idx, roll, pitch = idx[keep], roll[keep], pitch[keep]
            cm, sm, cp_, sp_ = cm[keep], sm[keep], cp_[keep], sp_[keep]
    if idx.size:
        bad = idx[:5] + offset
        raise AnkleFKNotConverged(
            f"ankle FK did not converge in {max_iter} iterations for {idx.size} of {len(psi)} solve(s) "
            f"(first indices {bad.tolist()}, psi={psi[idx[:3]].tolist()}): cranks outside the linkage's range?"
        )
    if not ok.all():
        bad = np.nonzero(~ok)[0][:5] + offset
        raise AnkleFKNotConverged(
            f"ankle FK: {int(np.sum(~ok))} solve(s) (first indices {bad.tolist()}) found only a pose on the other "
            "assembly branch or beyond a quarter turn: crank angles outside the linkage's range?"
        )
    return out


@lru_cache(maxsize=32)
def _neutral(link: AnkleLinkage) -> tuple[float, Array]:
    psi, jac = ankle_ik_jacobian(link, 0.0, 0.0)
    return float(psi[0]), np.linalg.inv(jac)


def _linear_guess(link: AnkleLinkage, psi: Array) -> Array:
    """Cold start: the neutral pose's linearisation, q = J0^-1 (psi - psi0)."""
    psi0, jinv = _neutral(link)
    x, y = psi[..., 0] - psi0, psi[..., 1] - psi0
    return np.stack([jinv[0, 0] * x + jinv[0, 1] * y, jinv[1, 0] * x + jinv[1, 1] * y], -1)


_GUESS_DEGREE = 4  # total degree of the FK start-point polynomial: ~1e-4 rad from the solution, so Newton takes 2 steps
_GUESS_MARGIN = 0.05  # rad beyond ankle.motor_limits that the polynomial is fitted over; outside: the linear guess
_GUESS_TERMS = tuple((i, j) for i in range(_GUESS_DEGREE + 1) for j in range(_GUESS_DEGREE + 1 - i))


@dataclass(frozen=True)
class _Guess:
    """FK start point: least-squares polynomial in (mean, half-difference) of the cranks, fitted once per linkage."""

    psi0: float
    lo: float
    hi: float
    coef: tuple[tuple[float, float], ...]  # one (roll, pitch) pair per _GUESS_TERMS entry

    @property
    def horner(self) -> tuple[tuple[tuple[float, float], ...], ...]:
        """coef[i][j] for s^i d^j, highest powers first at both levels (Horner order)."""
        table = dict(zip(_GUESS_TERMS, self.coef))
        return tuple(tuple(table[i, j] for j in range(_GUESS_DEGREE - i, -1, -1)) for i in range(_GUESS_DEGREE, -1, -1))


def _guess_features(s: Array, d: Array) -> Array:
    s_pow, d_pow = [np.ones_like(s)], [np.ones_like(d)]
    for _ in range(_GUESS_DEGREE):
        s_pow.append(s_pow[-1] * s)
        d_pow.append(d_pow[-1] * d)
    return np.stack([s_pow[i] * d_pow[j] for i, j in _GUESS_TERMS], -1)


def _guess_eval(model: _Guess, psi_minus: Any, psi_plus: Any) -> tuple[Any, Any]:
    """The start polynomial by Horner's rule, on floats or arrays alike (no BLAS: it contends on a busy machine)."""
    return _horner(model.horner, psi_minus - model.psi0, psi_plus - model.psi0)


def _horner(table: tuple[tuple[tuple[float, float], ...], ...], x: Any, y: Any) -> tuple[Any, Any]:
    s, d = 0.5 * (x + y), 0.5 * (x - y)
    roll: Any = 0.0
    pitch: Any = 0.0
    for row in table:
        in_r: Any = 0.0
        in_p: Any = 0.0
        for c_r, c_p in row:
            in_r = in_r * d + c_r
            in_p = in_p * d + c_p
        roll = roll * s + in_r
        pitch = pitch * s + in_p
    return roll, pitch


@lru_cache(maxsize=32)
def _guess_model(link: AnkleLinkage) -> _Guess:
    lo, hi = link.motor_limits
    wide = dataclasses.replace(link, motor_limits=(lo - _GUESS_MARGIN, hi + _GUESS_MARGIN))
    r, p = np.meshgrid(np.linspace(-1.0, 1.0, 161), np.linspace(-1.0, 1.0, 161), indexing="ij")
    ok = reachable(wide, r, p)
    q = np.stack([r[ok], p[ok]], -1)
    psi0 = neutral_angle(link)
    if len(q) < 4 * len(_GUESS_TERMS):  # a linkage with (almost) no workspace: the linearisation everywhere
        return _Guess(psi0, math.inf, -math.inf, tuple((0.0, 0.0) for _ in _GUESS_TERMS))
    psi, _ = ankle_ik_jacobian(link, q[:, 0], q[:, 1])
    x, y = psi[:, 0] - psi0, psi[:, 1] - psi0
    coef, *_ = np.linalg.lstsq(_guess_features(0.5 * (x + y), 0.5 * (x - y)), q, rcond=None)
    return _Guess(psi0, lo - _GUESS_MARGIN, hi + _GUESS_MARGIN, tuple((float(a), float(b)) for a, b in coef))


def _fk_start(link: AnkleLinkage, psi: Array) -> Array:
    """Cold start (n, 2) for crank angles psi (n, 2): the fitted polynomial, or the linearisation outside its fit."""
    model = _guess_model(link)
    roll, pitch = _guess_eval(model, psi[:, 0], psi[:, 1])
    q = np.stack([roll, pitch], -1)
    inside = np.all((psi >= model.lo) & (psi <= model.hi), axis=-1)
    if not inside.all():
        q[~inside] = _linear_guess(link, psi[~inside])
    return q


def neutral_angle(link: AnkleLinkage) -> float:
    """Crank angle (rad) of both cranks at roll = pitch = 0."""
    return _neutral(link)[0]


def neutral_jacobian(link: AnkleLinkage, eps: float | None = None) -> Array:
    """d[psi_minus, psi_plus] / d[roll, pitch] at the neutral pose, (2, 2), analytic (``eps`` is ignored)."""
    return ankle_ik_jacobian(link, 0.0, 0.0)[1]


# ------------------------------------------------------------------------------------------ scalar (plain math)


class AnkleSolver:
    """One linkage's scalar IK / Jacobian / FK on plain floats, constants precomputed: the 100 Hz loop's path."""

    __slots__ = ("_g", "_guess", "_jinv", "_psi0", "_table", "link")

    def __init__(self, link: AnkleLinkage) -> None:
        """Precompute the linkage's constants and its neutral linearisation (the cold-start guess)."""
        self.link = link
        self._g = _geom(link)
        psi0, jinv = _neutral(link)
        self._psi0 = psi0
        self._jinv = tuple(float(x) for x in jinv.ravel())
        self._guess = _guess_model(link)
        self._table = self._guess.horner

    def ik(self, roll: float, pitch: float) -> Pair:
        """(psi_minus, psi_plus) (rad) for one foot pose (rad, linkage coords); raises UnreachableAnklePose."""
        out = self.ik_jacobian(roll, pitch, False)
        return out[0], out[1]

    def within(self, roll: float, pitch: float, limits: Pair) -> bool:
        """True when the loop closes at this pose and both cranks lie within ``limits`` (rad); no exceptions (the
        100 Hz loop's reachability test, `Transmission.clip_feet`); a non-finite pose is never within."""
        return self.within_ik(roll, pitch, limits) is not None

    def within_ik(self, roll: float, pitch: float, limits: Pair) -> tuple[float, ...] | None:
        """``within``'s test, giving the crank pair (psi_minus, psi_plus) when it holds, None otherwise."""
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            return None
        out = _ik_scalar_raw(self._g, roll, pitch, False)
        if out is not None and limits[0] <= out[0] <= limits[1] and limits[0] <= out[1] <= limits[1]:
            return out
        return None

    def ik_jacobian(self, roll: float, pitch: float, with_jac: bool = True) -> tuple[float, ...]:
        """(psi_m, psi_p, dpsi_m/droll, dpsi_m/dpitch, dpsi_p/droll, dpsi_p/dpitch); raises UnreachableAnklePose."""
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            raise UnreachableAnklePose(f"ankle pose must be finite, got roll={roll}, pitch={pitch}")
        out = _ik_scalar_raw(self._g, roll, pitch, with_jac)
        if out is None:
            raise UnreachableAnklePose(f"ankle pose roll={roll:.6g}, pitch={pitch:.6g} is outside the linkage's reach")
        return out

    def fk(
        self,
        psi_minus: float,
        psi_plus: float,
        guess: Pair | None = None,
        tol: float = FK_TOL,
        max_iter: int = FK_MAX_ITER,
    ) -> Pair:
        """(roll, pitch) (rad, linkage coords) for one crank pair, by Newton from ``guess`` (default: linearised).

        Raises AnkleFKNotConverged (no pose within ``max_iter``), UnreachableAnklePose (non-finite input).
        """
        if not (math.isfinite(psi_minus) and math.isfinite(psi_plus)):
            raise UnreachableAnklePose(f"ankle FK inputs must be finite, got {psi_minus}, {psi_plus}")
        if guess is None:
            gm = self._guess
            if gm.lo <= psi_minus <= gm.hi and gm.lo <= psi_plus <= gm.hi:
                start = _horner(self._table, psi_minus - gm.psi0, psi_plus - gm.psi0)
            else:
                j00, j01, j10, j11 = self._jinv
                d_m, d_p = psi_minus - self._psi0, psi_plus - self._psi0
                start = j00 * d_m + j01 * d_p, j10 * d_m + j11 * d_p
            roll, pitch = start
        else:
            roll, pitch = float(guess[0]), float(guess[1])
            if not (math.isfinite(roll) and math.isfinite(pitch)):
                raise UnreachableAnklePose(f"ankle FK guess must be finite, got {guess}")
        g = self._g
        ax, az, l_crank, cx, cz, k = g.ax, g.az, g.l_crank, g.cx, g.cz, g.k
        two_l = 2.0 * l_crank
        ay0, cy0, ay1, cy1 = -1.0 * g.ay, -1.0 * g.cy, 1.0 * g.ay, 1.0 * g.cy  # the minus crank, the plus crank
        cm, sm, cp_, sp_ = math.cos(psi_minus), math.sin(psi_minus), math.cos(psi_plus), math.sin(psi_plus)
        cos, sin = math.cos, math.sin
        # Newton on the loop-closure residuals F = a cos psi + b sin psi - c at the target cranks (mm): defined
        # for every pose (no sqrt, no atan2), so a step cannot leave the domain; the branch is checked at the end.
        # Both cranks written out (the same expressions as ``_constraint``): no per-crank loop on the 100 Hz path.
        for _ in range(max_iter):
            cr, sr, cpt, spt = cos(roll), sin(roll), cos(pitch), sin(pitch)
            u = spt * cx + cpt * cz
            px = cpt * cx - spt * cz
            a = px - ax
            py = sr * u + cr * cy0
            pz = cr * u - sr * cy0
            b = az - pz
            f0 = a * cm + b * sm - (k - 2.0 * (px * ax + py * ay0 + pz * az)) / two_l
            j00 = py * sm - (py * az - pz * ay0) / l_crank
            j01 = -u * cm - cr * px * sm - (u * ax - (sr * ay0 + cr * az) * px) / l_crank
            s0 = b * cm - a * sm
            py = sr * u + cr * cy1
            pz = cr * u - sr * cy1
            b = az - pz
            f1 = a * cp_ + b * sp_ - (k - 2.0 * (px * ax + py * ay1 + pz * az)) / two_l
            j10 = py * sp_ - (py * az - pz * ay1) / l_crank
            j11 = -u * cp_ - cr * px * sp_ - (u * ax - (sr * ay1 + cr * az) * px) / l_crank
            s1 = b * cp_ - a * sp_
            det = j00 * j11 - j01 * j10
            if det == 0.0:
                break
            dr = (j11 * f0 - j01 * f1) / det
            dp = (j00 * f1 - j10 * f0) / det
            roll -= dr
            pitch -= dp
            if abs(dr) <= tol and abs(dp) <= tol:
                # dF/dpsi > 0: both cranks on the neutral branch; and a foot pose, not one a full turn away
                if s0 > 0.0 and s1 > 0.0 and abs(roll) < _QUARTER_TURN and abs(pitch) < _QUARTER_TURN:
                    return roll, pitch
                raise AnkleFKNotConverged(
                    f"ankle FK: for cranks ({psi_minus:.6g}, {psi_plus:.6g}) rad Newton found only a pose on the other "
                    "assembly branch or beyond a quarter turn: crank angles outside the linkage's range?"
                )
        raise AnkleFKNotConverged(
            f"ankle FK did not converge in {max_iter} iterations for psi=({psi_minus:.6g}, {psi_plus:.6g}): "
            "crank angles outside the linkage's range?"
        )


@lru_cache(maxsize=32)
def solver(link: AnkleLinkage) -> AnkleSolver:
    """The (cached) scalar solver of ``link``."""
    return AnkleSolver(link)


def ik_scalar(link: AnkleLinkage, roll: float, pitch: float) -> Pair:
    """(psi_minus, psi_plus) (rad) for one foot pose (rad, linkage coords); plain floats (see AnkleSolver)."""
    return solver(link).ik(roll, pitch)


def ik_jacobian_scalar(link: AnkleLinkage, roll: float, pitch: float) -> tuple[float, ...]:
    """(psi_m, psi_p, dpsi_m/droll, dpsi_m/dpitch, dpsi_p/droll, dpsi_p/dpitch) for one pose; plain floats."""
    return solver(link).ik_jacobian(roll, pitch)


def fk_scalar(
    link: AnkleLinkage,
    psi_minus: float,
    psi_plus: float,
    guess: Pair | None = None,
    tol: float = FK_TOL,
    max_iter: int = FK_MAX_ITER,
) -> Pair:
    """(roll, pitch) (rad, linkage coords) for one crank pair by Newton; plain floats (see AnkleSolver.fk)."""
    return solver(link).fk(psi_minus, psi_plus, guess, tol, max_iter)


def _ik_scalar_raw(g: _Geom, roll: float, pitch: float, with_jac: bool) -> tuple[float, ...] | None:
    """psi pair (and Jacobian row-major) for one pose, None where the loop cannot close; no checks (hot path).
    Both cranks written out, the same expressions as ``_crank_psi_jac``."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    u = sp * g.cx + cp * g.cz
    px = cp * g.cx - sp * g.cz
    a = px - g.ax
    ax, az, l_crank = g.ax, g.az, g.l_crank
    two_l = 2.0 * l_crank
    c_common = g.k - 2.0 * (px * ax)
    ay0, cy0, ay1, cy1 = -1.0 * g.ay, -1.0 * g.cy, 1.0 * g.ay, 1.0 * g.cy
    py0 = sr * u + cr * cy0
    pz0 = cr * u - sr * cy0
    b0 = az - pz0
    c0 = (c_common - 2.0 * (py0 * ay0 + pz0 * az)) / two_l
    s2 = a * a + b0 * b0 - c0 * c0
    if not s2 > 0.0:
        return None
    py1 = sr * u + cr * cy1
    pz1 = cr * u - sr * cy1
    b1 = az - pz1
    c1 = (c_common - 2.0 * (py1 * ay1 + pz1 * az)) / two_l
    t2 = a * a + b1 * b1 - c1 * c1
    if not t2 > 0.0:
        return None
    s0, s1 = math.sqrt(s2), math.sqrt(t2)
    hs0, hc0 = b0 * c0 - a * s0, a * c0 + b0 * s0  # h^2 (sin psi, cos psi)
    hs1, hc1 = b1 * c1 - a * s1, a * c1 + b1 * s1
    if not with_jac:
        return math.atan2(hs0, hc0), math.atan2(hs1, hc1)
    h2 = a * a + b0 * b0
    inv = 1.0 / (h2 * s0)
    jr0 = ((py0 * az - pz0 * ay0) / l_crank * h2 - py0 * hs0) * inv
    jp0 = ((u * ax - (sr * ay0 + cr * az) * px) / l_crank * h2 + u * hc0 + cr * px * hs0) * inv
    h2 = a * a + b1 * b1
    inv = 1.0 / (h2 * s1)
    jr1 = ((py1 * az - pz1 * ay1) / l_crank * h2 - py1 * hs1) * inv
    jp1 = ((u * ax - (sr * ay1 + cr * az) * px) / l_crank * h2 + u * hc1 + cr * px * hs1) * inv
    return math.atan2(hs0, hc0), math.atan2(hs1, hc1), jr0, jp0, jr1, jp1
