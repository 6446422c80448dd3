"""A dedicated primal-dual interior-point solver for eq. (5) (the fast path of the reward fit).

Eq. (5) as a cone program ``min cᵀx  s.t.  G x + s = h,  s ∈ K``, with x = (θ, ξ, τ):

* θ = (u, w, b) ∈ ℝᵖ, p = n(n+1)/2 + n + 1, u the upper triangle of W (``np.triu_indices``
  order). The reward of a sample is ρ = φᵀθ with φ = (½q, x, 1), q_a = x_j x_k (j = k) or
  2 x_j x_k (j < k);
* ξ_k ≥ 0, one slack per hinge row k = (distinct feature row i(k), threshold l, label y_k) with
  weight c_k (the weights of all samples that share x, l and y, summed);
* τ_a ≥ |θ_a| for the L1 terms (weight λ1 on diagonal entries of W, 2λ1 on off-diagonal ones,
  λ2 on w; entries with weight 0 get no τ).

K is the non-negative orthant (hinges, ξ ≥ 0, τ ± θ ≥ 0) times one n × n PSD cone for
−W − εI. The method is the infeasible primal-dual path-following method with Nesterov–Todd
scaling and Mehrotra's predictor-corrector, as in CVXOPT's ``coneqp`` (L. Vandenberghe, "The
CVXOPT linear and quadratic cone program solvers", technical report, 2010), written for this structure:
the KKT system reduces, after eliminating ξ and τ (diagonal), to one p × p positive definite
system Φᵀ diag(g) Φ + diag + H_psd with Φ the (m, p) matrix of *distinct* feature rows. One
iteration costs O(m p² + p³) (m ≈ 410, p = 91 on a 16-subject split), instead of a sparse
factorisation over all (N (S − 1)) hinge rows.

The caller (:class:`gaitloop.core.reward.RewardFitter`) falls back to Clarabel whenever the
status here is not ``"optimal"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
from scipy.linalg.blas import dsyrk as _syrk
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs

__all__ = ["IPM_TOL", "IpmResult", "solve_ipm"]

IPM_TOL = 1e-7
"""Relative duality gap and relative primal/dual residual at which the method stops."""

ACCEPT_TOL = 1e-6
"""If the method stalls, its last iterate is still accepted at this tolerance (Clarabel's
``reward.SOLVER_TOL``); otherwise the status is not optimal."""

_STEP = 0.99  # fraction of the step to the cone boundary
_REFINE = 1  # iterative refinement steps per KKT solve of the combined direction ...
_REFINE_BELOW = 1e-3  # ... once the relative gap is below this
_STALL = 2  # iterations without a better iterate (once one meets ACCEPT_TOL) before stopping


@dataclass(frozen=True)
class IpmResult:
    """Solution of eq. (5) by :func:`solve_ipm`.

    Attributes:
        W: (n, n) symmetric (not yet projected onto W ⪯ −εI).
        w: (n,).
        b: offset.
        status: ``"optimal"``, or why not (``"max_iter"``, ``"numerical"``).
        iterations: interior-point iterations.
        objective: cᵀx, the primal objective of eq. (5).
        gap: relative duality gap at the returned point.
    """

    W: np.ndarray
    w: np.ndarray
    b: float
    status: str
    iterations: int
    objective: float
    gap: float


@dataclass
class _Scaling:
    """Nesterov–Todd scaling at (s, z): LP blocks w = √(s/z), the PSD block R (W z = RᵀZR)."""

    d: np.ndarray  # z/s for the LP blocks, (K + K + na + na,)
    wl: np.ndarray  # √(s/z)
    lam_l: np.ndarray  # √(s z)
    R: np.ndarray  # (n, n)
    Rinv: np.ndarray  # (n, n)
    T: np.ndarray  # RRᵀ
    Tinv: np.ndarray  # (RRᵀ)⁻¹
    lam_s: np.ndarray  # (n,) eigenvalues of the scaled PSD point Λ


class _Problem:
    """The cone program of one fit, its operators G, Gᵀ and the reduced KKT solve."""

    def __init__(
        self, X: np.ndarray, labels: np.ndarray, weights: np.ndarray, levels: int,
        l1_quadratic: float, l1_linear: float, eps: float,
    ) -> None:
        N, n = X.shape
        Xu, inv = np.unique(X, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        m = Xu.shape[0]
        iu, ju = np.triu_indices(n)
        self.n, self.nu, self.m = n, iu.size, m
        self.iu, self.ju = iu, ju
        off = iu != ju
        self.off = off
        q = Xu[:, iu] * Xu[:, ju] * np.where(off, 2.0, 1.0)
        self.Phi = np.asfortranarray(np.hstack([0.5 * q, Xu, np.ones((m, 1))]))
        p = self.p = self.Phi.shape[1]
        # hinge rows: one per (distinct row, threshold, label), weights summed
        L = levels - 1
        thr = np.arange(1, levels) + 0.5
        y = np.where(labels[:, None] > thr[None, :], 1.0, -1.0)  # (N, L)
        rows = np.repeat(inv, L)
        lev = np.tile(np.arange(L), N)
        lab = (y.reshape(-1) > 0).astype(np.int64)
        key = (rows * L + lev) * 2 + lab
        ukey, kinv = np.unique(key, return_inverse=True)
        self.c_h = np.bincount(kinv.reshape(-1), weights=np.repeat(weights, L), minlength=ukey.size)
        self.hi = ukey // (2 * L)
        self.hl = (ukey // 2) % L
        self.hy = np.where(ukey % 2 == 1, 1.0, -1.0)
        self.K = ukey.size
        self.h1 = -1.0 - self.hy * thr[self.hl]
        # L1 weights of θ (b is free)
        omega = np.concatenate([np.where(off, 2.0 * l1_quadratic, l1_quadratic),
                                np.full(n, float(l1_linear))])
        self.A = np.flatnonzero(omega > 0)
        self.omega = omega[self.A]
        self.na = self.A.size
        self.eps = eps
        self.c = np.concatenate([np.zeros(p), self.c_h, self.omega])
        self.nx = p + self.K + self.na
        self.nl = 2 * self.K + 2 * self.na
        self.hl_vec = np.concatenate([self.h1, np.zeros(self.K + 2 * self.na)])
        self.hS = -eps * np.eye(n)
        sv = self._sv = np.where(off, 2.0, 1.0)
        self._hp_scale = 0.5 * np.outer(sv, sv)
        self._ii, self._ij = iu[:, None] * n + iu[None, :], iu[:, None] * n + ju[None, :]
        self._ji, self._jj = ju[:, None] * n + iu[None, :], ju[:, None] * n + ju[None, :]

    def psd_hessian(self, T: np.ndarray) -> np.ndarray:
        """(nu, nu) matrix of u ↦ Gᵀ_psd(T Wmat(u) T): ⟨E_a, T E_b T⟩ for the basis matrices
        E_a of u, = ½ s_a s_b (T_ik T_jl + T_il T_jk) for a = (i, j), b = (k, l), s = 1 on the
        diagonal and 2 off it."""
        t = T.reshape(-1)
        return self._hp_scale * (t.take(self._ii) * t.take(self._jj)
                                 + t.take(self._ij) * t.take(self._ji))

    # x = (θ, ξ, τ); s, z = (LP vector of length nl, symmetric (n, n) matrix)

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, K = self.p, self.K
        return x[:p], x[p : p + K], x[p + K :]

    def wmat(self, u: np.ndarray) -> np.ndarray:
        M = np.zeros((self.n, self.n))
        M[self.iu, self.ju] = u
        M[self.ju, self.iu] = u
        return M

    def G(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        th, xi, tau = self.split(x)
        rho = self.Phi @ th
        thA = th[self.A]
        lp = np.concatenate([-self.hy * rho[self.hi] - xi, -xi, thA - tau, -thA - tau])
        return lp, self.wmat(th[: self.nu])

    def GT(self, zl: np.ndarray, Z: np.ndarray) -> np.ndarray:
        K, na = self.K, self.na
        z1, z2, z3, z4 = zl[:K], zl[K : 2 * K], zl[2 * K : 2 * K + na], zl[2 * K + na :]
        th = self.Phi.T @ np.bincount(self.hi, weights=-self.hy * z1, minlength=self.m)
        th[self.A] += z3 - z4
        th[: self.nu] += Z[self.iu, self.ju] * self._sv
        return np.concatenate([th, -z1 - z2, -z3 - z4])

    def factor(self, sc: _Scaling) -> _Factor:
        """Factorise the reduced normal matrix Gᵀ D G on θ (D = (WᵀW)⁻¹)."""
        K, na = self.K, self.na
        d = sc.d
        d1, d2, d3, d4 = d[:K], d[K : 2 * K], d[2 * K : 2 * K + na], d[2 * K + na :]
        e12, e34 = d1 + d2, d3 + d4
        g = np.bincount(self.hi, weights=d1 * d2 / e12, minlength=self.m)
        F = np.sqrt(g)[:, None] * self.Phi  # Fortran order, as syrk wants it
        H = _syrk(1.0, F, trans=1, lower=1)  # lower triangle of FᵀF
        H[self.A, self.A] += 4.0 * d3 * d4 / e34
        H[: self.nu, : self.nu] += self.psd_hessian(sc.Tinv)
        L, info = _potrf(H, lower=1, clean=0, overwrite_a=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"normal matrix not positive definite (potrf info {info})")
        return _Factor(d, L, d1, d2, d3, d4, e12, e34, d4 - d3)

    def solve(
        self, fac: _Factor, sc: _Scaling,
        bx: np.ndarray, bzl: np.ndarray, bZ: np.ndarray, refine: int = _REFINE,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Solve [0 Gᵀ; G −WᵀW] [dx; dz] = [bx; bz] → (dx, dz LP part, dZ), with ``refine``
        steps of iterative refinement on the full system (the normal equations lose accuracy
        as the scaling grows ill-conditioned near the optimum)."""
        dx, dzl, dZ = self._solve_once(fac, sc, bx, bzl, bZ)
        T = sc.T
        for _ in range(refine):
            gl, gS = self.G(dx)
            ex = bx - self.GT(dzl, dZ)
            ezl = bzl - (gl - dzl / fac.d)
            ezS = bZ - (gS - T @ dZ @ T)
            cx, czl, cZ = self._solve_once(fac, sc, ex, ezl, 0.5 * (ezS + ezS.T))
            dx, dzl, dZ = dx + cx, dzl + czl, dZ + cZ
        return dx, dzl, dZ

    def _solve_once(
        self, fac: _Factor, sc: _Scaling, bx: np.ndarray, bzl: np.ndarray, bZ: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One block-elimination solve (bx = Gᵀ dz, bz = G dx − WᵀW dz, written out)."""
        K, na, p = self.K, self.na, self.p
        d1, d2, d3, d4 = fac.d1, fac.d2, fac.d3, fac.d4
        bz1, bz2 = bzl[:K], bzl[K : 2 * K]
        bz3, bz4 = bzl[2 * K : 2 * K + na], bzl[2 * K + na :]
        Tinv = sc.Tinv
        rxi = bx[p : p + K] - d1 * bz1 - d2 * bz2
        rtau = bx[p + K :] - d3 * bz3 - d4 * bz4
        rth = bx[:p] + self.Phi.T @ np.bincount(
            self.hi, weights=-self.hy * d1 * (bz1 + rxi / fac.e12), minlength=self.m)
        rth[self.A] += d3 * bz3 - d4 * bz4 - fac.d43 * rtau / fac.e34
        rth[: self.nu] += (Tinv @ bZ @ Tinv)[self.iu, self.ju] * self._sv
        dth, _ = _potrs(fac.L, rth, lower=1)
        rh = (self.Phi @ dth)[self.hi]
        dxi = (rxi - d1 * self.hy * rh) / fac.e12
        thA = dth[self.A]
        dtau = (rtau - fac.d43 * thA) / fac.e34
        dzl = np.concatenate([d1 * (-self.hy * rh - dxi - bz1), d2 * (-dxi - bz2),
                              d3 * (thA - dtau - bz3), d4 * (-thA - dtau - bz4)])
        dZ = Tinv @ (self.wmat(dth[: self.nu]) - bZ) @ Tinv
        return np.concatenate([dth, dxi, dtau]), dzl, 0.5 * (dZ + dZ.T)


@dataclass
class _Factor:
    """The factorised reduced normal matrix and the LP scaling blocks it was built from."""

    d: np.ndarray  # z/s, all LP blocks
    L: np.ndarray  # lower Cholesky factor of the (p, p) reduced matrix
    d1: np.ndarray
    d2: np.ndarray
    d3: np.ndarray
    d4: np.ndarray
    e12: np.ndarray  # d1 + d2
    e34: np.ndarray  # d3 + d4
    d43: np.ndarray  # d4 − d3


def _scaling(sl: np.ndarray, zl: np.ndarray, S: np.ndarray, Z: np.ndarray) -> _Scaling:
    L1 = np.linalg.cholesky(S)
    L2 = np.linalg.cholesky(Z)
    _, lam, Vt = np.linalg.svd(L2.T @ L1)
    L1inv = la.solve_triangular(L1, np.eye(L1.shape[0]), lower=True, check_finite=False)
    R = (L1 @ Vt.T) / np.sqrt(lam)[None, :]
    Rinv = np.sqrt(lam)[:, None] * (Vt @ L1inv)
    return _Scaling(zl / sl, np.sqrt(sl / zl), np.sqrt(sl * zl), R, Rinv, R @ R.T, Rinv.T @ Rinv,
                    lam)


def _max_step(lam_l: np.ndarray, lam_s: np.ndarray, dl1: np.ndarray, dl2: np.ndarray,
              dS1: np.ndarray, dS2: np.ndarray) -> float:
    """Largest α with λ + α·d in the cone for the two directions (d_l1, d_S1), (d_l2, d_S2) in
    scaled coordinates (∞ if unbounded)."""
    lo = min(float((dl1 / lam_l).min(initial=0.0)), float((dl2 / lam_l).min(initial=0.0)))
    isq = 1.0 / np.sqrt(lam_s)
    M = np.stack([dS1, dS2]) * (isq[:, None] * isq[None, :])
    lo = min(lo, float(np.linalg.eigvalsh(0.5 * (M + M.transpose(0, 2, 1)))[:, 0].min()))
    return np.inf if lo >= 0 else -1.0 / lo


def _shift_into_cone(vl: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CVXOPT's initial point: v + (1 + α) e when v is not in the interior (α = −min eig)."""
    alpha = max(-vl.min(initial=np.inf), -np.linalg.eigvalsh(V)[0])
    if alpha >= -1e-8 * max(float(np.linalg.norm(vl)), float(np.linalg.norm(V)), 1.0):
        vl = vl + (1.0 + alpha)
        V = V + (1.0 + alpha) * np.eye(V.shape[0])
    return vl, V


def solve_ipm(
    X: np.ndarray,
    labels: np.ndarray,
    weights: np.ndarray,
    *,
    levels: int,
    l1_quadratic: float,
    l1_linear: float,
    eps: float,
    tol: float = IPM_TOL,
    max_iter: int = 60,
) -> IpmResult:
    """Solve eq. (5) by the interior-point method of the module docstring.

    Args:
        X: scaled features (N, n); rows with weight 0 are ignored.
        labels: ratings on the model scale 1..S, shape (N,).
        weights: sample weights c_i ≥ 0, shape (N,).
        levels: S (2 or 3).
        l1_quadratic, l1_linear: λ1, λ2 ≥ 0.
        eps: ε > 0 of W ⪯ −εI.
        tol: stopping tolerance (relative gap and residuals).
        max_iter: iteration limit.

    Returns:
        An :class:`IpmResult`; its status is ``"optimal"`` only when the tolerance was met (or,
        after a stall, :data:`ACCEPT_TOL`).
    """
    keep = np.asarray(weights, dtype=float) > 0
    pr = _Problem(np.asarray(X, dtype=float)[keep], np.asarray(labels)[keep],
                  np.asarray(weights, dtype=float)[keep], levels, l1_quadratic, l1_linear, eps)
    n, nl = pr.n, pr.nl
    nu_deg = nl + n
    hnorm = max(1.0, float(np.hypot(np.linalg.norm(pr.hl_vec), np.linalg.norm(pr.hS))))
    cnorm = max(1.0, float(np.linalg.norm(pr.c)))
    eye = np.eye(n)
    try:
        # initial point as in coneqp: least squares with W = I, then shifted into the cone
        ident = _Scaling(np.ones(nl), np.ones(nl), np.ones(nl), eye, eye, eye, eye, np.ones(n))
        fac = pr.factor(ident)
        x, zl, Z = pr.solve(fac, ident, np.zeros(pr.nx), pr.hl_vec, pr.hS)
        sl, S = _shift_into_cone(-zl, -Z)
        _, zl, Z = pr.solve(fac, ident, -pr.c, np.zeros(nl), np.zeros((n, n)))
        zl, Z = _shift_into_cone(zl, Z)
    except (np.linalg.LinAlgError, la.LinAlgError):
        return IpmResult(np.zeros((n, n)), np.zeros(n), 0.0, "numerical", 0, np.nan, np.inf)

    best: tuple[float, np.ndarray, float] | None = None  # (error, x, relative gap)
    since_best = 0
    status, it, relgap = "max_iter", 0, np.inf
    for it in range(1, max_iter + 1):
        gl, gS = pr.G(x)
        rzl, rZ = gl + sl - pr.hl_vec, gS + S - pr.hS
        rx = pr.GT(zl, Z) + pr.c
        gap = float(sl @ zl + np.sum(S * Z))
        pcost = float(pr.c @ x)
        dcost = -float(pr.hl_vec @ zl + np.sum(pr.hS * Z))
        pres = float(np.hypot(np.linalg.norm(rzl), np.linalg.norm(rZ))) / hnorm
        dres = float(np.linalg.norm(rx)) / cnorm
        relgap = gap / max(1.0, abs(pcost), abs(dcost))
        err = max(pres, dres, relgap)
        if err <= tol:
            status = "optimal"
            break
        if err <= ACCEPT_TOL and (best is None or err < best[0]):
            best, since_best = (err, x.copy(), relgap), 0
        elif best is not None:
            since_best += 1
            if since_best >= _STALL:
                break
        try:
            sc = _scaling(sl, zl, S, Z)
            fac = pr.factor(sc)
            mu = gap / nu_deg
            lam_l, lam_s = sc.lam_l, sc.lam_s
            Lam = np.diag(lam_s)
            # predictor (affine) direction: v = −λ, bz = −rz + s
            dx, dzl, dZ = pr.solve(fac, sc, -rx, -rzl + sl, -rZ + S, refine=0)
            dzl_t = dzl * sc.wl  # W dz, LP: √(s/z)·dz
            dZ_t = sc.R.T @ dZ @ sc.R
            dsl_t = -lam_l - dzl_t
            dS_t = -Lam - dZ_t
            a_aff = min(1.0, _max_step(lam_l, lam_s, dsl_t, dzl_t, dS_t, dZ_t))
            # Mehrotra's centring: σ = (μ_aff / μ)³ at the affine step's end point
            mu_aff = (float((lam_l + a_aff * dsl_t) @ (lam_l + a_aff * dzl_t))
                      + float(np.sum((Lam + a_aff * dS_t) * (Lam + a_aff * dZ_t)))) / nu_deg
            sigma = min(1.0, max(0.0, mu_aff / mu)) ** 3
            # corrector: rc = −λ∘λ − Δs̃∘Δz̃ + σμe, v = λ ⋄ rc
            rcl = -lam_l * lam_l - dsl_t * dzl_t + sigma * mu
            P = dS_t @ dZ_t
            rcS = -Lam @ Lam - 0.5 * (P + P.T) + sigma * mu * eye
            vl = rcl / lam_l
            vS = 2.0 * rcS / (lam_s[:, None] + lam_s[None, :])
            bzl = -(1.0 - sigma) * rzl - sc.wl * vl
            bZ = -(1.0 - sigma) * rZ - sc.R @ vS @ sc.R.T
            dx, dzl, dZ = pr.solve(fac, sc, -(1.0 - sigma) * rx, bzl, bZ,
                                   refine=_REFINE if relgap < _REFINE_BELOW else 0)
            # ds from the primal equation G dx + ds = −(1 − σ) rz, so that the primal residual
            # falls exactly (through the scaling it would carry the error of an
            # ill-conditioned R)
            gl, gS = pr.G(dx)
            dsl = -(1.0 - sigma) * rzl - gl
            dS = -(1.0 - sigma) * rZ - gS
            dzl_t = dzl * sc.wl
            dZ_t = sc.R.T @ dZ @ sc.R
            dsl_t = dsl / sc.wl
            dS_t = sc.Rinv @ dS @ sc.Rinv.T
            alpha = min(1.0, _STEP * _max_step(lam_l, lam_s, dsl_t, dzl_t, dS_t, dZ_t))
        except (np.linalg.LinAlgError, la.LinAlgError, FloatingPointError):
            status = "numerical"
            break
        if not np.isfinite(alpha) or alpha < 1e-10:
            status = "numerical"
            break
        x = x + alpha * dx
        sl = sl + alpha * dsl
        S = S + alpha * 0.5 * (dS + dS.T)
        zl = zl + alpha * dzl
        Z = Z + alpha * dZ
    if status != "optimal" and best is not None:  # stalled below Clarabel's tolerance
        status, x, relgap = "optimal", best[1], best[2]
    th = x[: pr.p]
    W = pr.wmat(th[: pr.nu])
    return IpmResult(W, th[pr.nu : pr.nu + n].copy(), float(th[-1]), status, it,
                     float(pr.c @ x), float(relgap))
