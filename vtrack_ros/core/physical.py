"""Physical consistency of the estimated parameters φ̂: a projection in the metric of K5.

The adaptation law (33) moves φ̂ freely; nothing in it keeps a mass positive or an inertia
realisable, and a hold that compensates gravity with such a φ̂ (or a feedforward F φ̂ with a
negative inertia) is not the torque of any arm. Per body the 10 parameters
φ_b = [m, m c (3), I_o (Ixx Ixy Iyy Ixz Iyz Izz)] (pinocchio's ``toDynamicParameters``,
inertia about the body origin) map linearly and one to one onto the pseudo-inertia
J = [[Σ, h], [hᵀ, m]], Σ = ½ tr(I_o) 1 − I_o (the second moment of the mass about the origin),
h = m c, and a mass distribution with these parameters exists iff J ⪰ 0 (Wensing, Patel, Kim
and Kuindersma, "Linear matrix inequalities for physically consistent inertial parameter
identification", IEEE RA-L 2017): m ≥ 0, the inertia about the centre of mass positive
semi-definite and satisfying the triangle inequality.

The physical set C (:class:`PhysicalSet`): per body J ⪰ 0 and m ≥ ``MIN_MASS_FRACTION`` of
its initial mass (the hold's gravity needs mass); armature, viscous and Coulomb friction ≥ 0.
Bodies that are not physical at the start (e.g. massless) are left alone.

:meth:`PhysicalSet.project` returns φ̂⁺ = argmin over C of ‖φ − φ_u‖²_W, W = K5 =
diag(1/scale²) up to the common factor h̄/γ (:mod:`vtrack_ros.core.gains`): the projection the
Lyapunov argument of (33) needs, since for the true φ ∈ C it gives ‖φ̂⁺ − φ‖_K5 ≤ ‖φ_u − φ‖_K5,
so V (41) does not grow by it. W is diagonal, so the bodies and the friction entries separate;
a friction entry is clipped at 0 (exact), a body is solved by outer approximation: at the
current point the eigenvector v of J's least eigenvalue (in the scaled J̃ = A J A,
A = diag(1/ℓ, 1/ℓ, 1/ℓ, 1)/√m(0), ℓ the initial radius of gyration about the origin) gives the
linear cut vᵀ J̃(φ) v ≥ 0, which every point of C satisfies; φ is the W-projection onto all
cuts so far and the mass bound (a small quadratic programme, solved exactly by its active
set), until J̃'s least eigenvalue is ≥ −``TOL``; what is left of it (≤ 1e-9) is removed by a
move toward a point deep inside, so the result is in C exactly. Every iterate is the
W-projection onto a superset of C, so each one, not only the limit, is no farther from the
true φ. The cuts active in a body's last projection start its next one (φ̂ moves little in
a control period): in the closed loop one or two programmes per projection (3-DOF arm, 0.5×
parameters). A φ̂ that is already in C is returned unchanged (bit for bit).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

MIN_MASS_FRACTION = 0.1  # least mass of a body, × its initial mass
TOL = 1e-9  # least eigenvalue of the scaled J̃ (entries ~1) accepted as ≥ 0
MAX_CUTS = 60  # outer-approximation iterations per body at most
_KEEP = 5  # cuts kept from one iteration to the next (the active ones first)


def _basis() -> np.ndarray:
    """E (10, 4, 4): J(φ_b) = Σ_k φ_b[k] E[k] (module docstring)."""
    E = np.zeros((10, 4, 4))
    E[0, 3, 3] = 1.0
    for k in range(3):  # h = m c
        E[1 + k, k, 3] = E[1 + k, 3, k] = 1.0
    upper = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))  # Ixx Ixy Iyy Ixz Iyz Izz
    for k, (i, j) in enumerate(upper):
        unit = np.zeros((3, 3))
        unit[i, j] = unit[j, i] = 1.0
        E[4 + k, :3, :3] = 0.5 * np.trace(unit) * np.eye(3) - unit  # Σ = ½ tr(I) 1 − I
    return E


_E = _basis()
_E_FLAT = _E.reshape(10, 16)


def pseudo_inertia(body: np.ndarray) -> np.ndarray:
    """J (4, 4) of one body's 10 parameters (module docstring)."""
    return (body @ _E_FLAT).reshape(4, 4)


def body_parameters(J: np.ndarray) -> np.ndarray:
    """The 10 parameters (10,) of a pseudo-inertia J (4, 4): the inverse of pseudo_inertia
    (m = J₃₃, m c = J[:3, 3], I_o = tr(Σ) 1 − Σ)."""
    I_o = np.trace(J[:3, :3]) * np.eye(3) - J[:3, :3]
    upper = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))
    return np.concatenate([[J[3, 3]], J[:3, 3], [I_o[i, j] for i, j in upper]])


@dataclass(frozen=True)
class PhysicalSet:
    """The physical set C of φ (module docstring) and the K5-metric projection onto it.

    ``min_mass`` (n,) [kg], NaN for a body left alone; ``scaling`` (n, 4): the diagonal of A
    per body; ``interior`` (n, 10): per body a point well inside C, J̃ ⪰ 0.01 (φ(0) plus
    1 % of the body whose J̃ is 1); ``weights`` (10 n,): W = diag(1/scale²) of the bodies."""

    n: int
    min_mass: np.ndarray
    scaling: np.ndarray
    interior: np.ndarray
    interior_least: np.ndarray  # (n,) J̃'s least eigenvalue there (≥ 0.01)
    weights: np.ndarray
    # body: its last kept cuts; "reference": (bodies (10 n,), the squared Weyl margins (n,)) where
    # J̃'s least eigenvalues were last computed (outside)
    hints: dict = field(default_factory=dict, compare=False)

    @classmethod
    def of(cls, phi0: np.ndarray, n: int, scales: np.ndarray) -> PhysicalSet:
        """C around φ̂(0) (n_phi,) for an n-body arm, in the metric of ``scales`` (n_phi,; only
        the bodies' matter: the friction entries are clipped, exact in any diagonal metric)."""
        min_mass, scaling, interior = np.full(n, np.nan), np.ones((n, 4)), np.zeros((n, 10))
        for i in range(n):
            body = phi0[10 * i : 10 * i + 10]
            J = pseudo_inertia(body)
            m = body[0]
            if m > 0 and np.linalg.eigvalsh(J)[0] >= -TOL * np.abs(J).max():
                length = max(np.sqrt(max(np.trace(J[:3, :3]), 0.0) / m), 1e-3)
                min_mass[i] = MIN_MASS_FRACTION * m
                scaling[i] = np.array([1 / length] * 3 + [1.0]) / np.sqrt(m)
                interior[i] = body + 0.01 * body_parameters(np.diag(scaling[i] ** -2.0))
        J_int = np.array([pseudo_inertia(b) for b in interior]) * scaling[:, :, None]
        least = np.linalg.eigvalsh(J_int * scaling[:, None, :])[:, 0]
        weights = 1.0 / np.asarray(scales, dtype=float)[: 10 * n] ** 2
        return cls(n, min_mass, scaling, interior, least, weights)

    def _least(self, i: int, body: np.ndarray) -> tuple[float, np.ndarray]:
        """(least eigenvalue of J̃, its cut row (10,)) for body i: row · φ_b = vᵀ J̃(φ_b) v."""
        a = self.scaling[i]
        eig, V = np.linalg.eigh(a[:, None] * pseudo_inertia(body) * a[None, :])
        w = a * V[:, 0]
        return float(eig[0]), _E_FLAT @ np.outer(w, w).ravel()

    def outside(self, phi: np.ndarray) -> np.ndarray:
        """Indices of the bodies of φ (n_phi,) that are not in C (a body left alone never is).

        J̃'s least eigenvalues come from one batched call, except where Weyl's inequality
        λ_min(J̃ + ΔJ̃) ≥ λ_min(J̃) − ‖ΔJ̃‖_F from the last point where they were computed
        (``hints["reference"]``) already shows every body inside (φ̂ moves little in a step):
        ‖ΔJ̃_i‖_F² ≤ (λ_min,i + TOL)², the squares of every body at once from one quadratic
        form (numpy's per-call cost dominates at this size)."""
        m = 10 * self.n
        bodies = phi[:m].reshape(self.n, 10)
        if "gram" not in self.hints:  # fixed by the scaling: made once, kept in hints
            scale2 = self.scaling[:, :, None] * self.scaling[:, None, :]  # J̃ = A J A entrywise
            # ‖ΔJ̃_i‖_F² = Δφ_i G_i Δφ_iᵀ, G_i = M_i M_iᵀ (10, 10), M_i = E ⊙ A_i A_iᵀ: the
            # blocks of one (10 n, 10 n) matrix
            M = _E_FLAT[None] * scale2.reshape(self.n, 1, 16)
            gram = np.zeros((m, m))
            for i, G_i in enumerate(M @ M.transpose(0, 2, 1)):
                gram[10 * i : 10 * i + 10, 10 * i : 10 * i + 10] = G_i
            sums = np.kron(np.eye(self.n), np.ones(10))  # (n, 10 n): the sum over each body
            self.hints.update(scale2=scale2, gram=gram, sums=sums)
        light = bodies[:, 0] < self.min_mass
        reference = self.hints.get("reference")
        if reference is not None and not np.count_nonzero(light):
            d = phi[:m] - reference[0]
            norm2 = self.hints["sums"] @ ((self.hints["gram"] @ d) * d)  # ‖ΔJ̃_i‖_F² (n,)
            if np.count_nonzero(norm2 <= reference[1]) == self.n:  # (np.all costs more)
                return np.zeros(0, dtype=int)
        scaled = (bodies @ _E_FLAT).reshape(self.n, 4, 4) * self.hints["scale2"]
        least = np.linalg.eigvalsh(scaled)[:, 0]
        least = np.where(np.isfinite(self.min_mass), least, np.inf)  # bodies left alone
        margin = least + TOL  # ‖ΔJ̃_i‖_F may grow to this; none where the body is outside
        self.hints["reference"] = (phi[:m].copy(), np.where(margin >= 0, margin**2, -1.0))
        bad = light | (least < -TOL)
        return np.flatnonzero(bad & np.isfinite(self.min_mass))

    def contains(self, phi: np.ndarray) -> bool:
        """Whether φ (n_phi,) is in C."""
        return len(self.outside(phi)) == 0 and bool(np.all(phi[10 * self.n :] >= 0.0))

    def project(self, phi: np.ndarray) -> np.ndarray:
        """argmin over C of ‖φ' − φ‖²_W (n_phi,) (module docstring); φ itself if in C."""
        bad = self.outside(phi)
        negative = np.count_nonzero(phi[10 * self.n :] < 0.0) > 0
        if len(bad) == 0 and not negative:
            return phi
        out = phi.copy()
        for i in bad:
            out[10 * i : 10 * i + 10] = self._project_body(i, phi[10 * i : 10 * i + 10])
        out[10 * self.n :] = np.maximum(out[10 * self.n :], 0.0)
        return out

    def _project_body(self, i: int, body: np.ndarray) -> np.ndarray:
        """Body i's W-projection onto C by outer approximation (module docstring)."""
        w_inv = 1.0 / self.weights[10 * i : 10 * i + 10]
        # C φ_b ≥ d: the mass, the cuts active in the last projection (valid for C wherever
        # they came from; the boundary point moves little from one step to the next), new cuts
        rows = [np.eye(10)[0], *self.hints.get(i, [])]
        bounds = [self.min_mass[i]] + [0.0] * (len(rows) - 1)
        point = body
        for _ in range(MAX_CUTS):
            least, row = self._least(i, point)
            if least >= -TOL and point[0] >= self.min_mass[i] * (1 - TOL):
                return self._inside(i, point, least)
            rows.append(row)
            bounds.append(0.0)
            solved = _min_distance(body, w_inv, np.array(rows), np.array(bounds))
            if solved is None:  # a safeguard: rounding in a near-singular Q
                break
            point, mu = solved
            # kept: the active cuts, then the newest others (both help the next iterate)
            order = sorted(range(1, len(rows)), key=lambda k: (mu[k] <= 0, -k))[: _KEEP - 1]
            rows = [rows[0]] + [rows[k] for k in sorted(order)]
            bounds = bounds[: len(rows)]
            self.hints[i] = rows[1:]
        return self._inside(i, point, self._least(i, point)[0])

    def _inside(self, i: int, point: np.ndarray, least: float) -> np.ndarray:
        """``point`` moved toward body i's interior point φ(0) + 1 % of A⁻² just far enough that
        J̃'s least eigenvalue (concave in φ) is ≥ 0: a move of the order of the remaining
        violation (≤ TOL after convergence), so that the result is physical exactly; ``least``:
        J̃'s least eigenvalue at ``point``."""
        if least >= 0.0:
            return point
        inner = self.interior[i]
        t = -least / (self.interior_least[i] - least)
        return point + t * (inner - point)


def _min_distance(
    x: np.ndarray, w_inv: np.ndarray, C: np.ndarray, d: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """(argmin ‖p − x‖²_W s.t. C p ≥ d, the multipliers μ (k,) of its rows made unit in the
    metric) for k ≤ _KEEP + 1 rows: the smallest active set whose multipliers are ≥ 0 and whose
    point meets every row (the KKT conditions of this convex problem). In u = W^½ (p − x) the
    rows are G = C W^-½, scaled to unit length; p = x + W^-½ Gᵀ μ. None if rounding leaves
    no such set."""
    root = np.sqrt(w_inv)
    G = C * root
    norm = np.linalg.norm(G, axis=1)
    G, r = G / norm[:, None], (d - C @ x) / norm  # needed: Q μ ≥ r
    Q = G @ G.T
    slack = 1e-14 + 1e-11 * np.abs(r).max()
    mu = _dual_active_set(Q, r, slack)
    if mu is None:  # rounding stalled the active-set method
        mu = _exhaustive_active_set(Q, r, slack)
    return None if mu is None else (x + root * (G.T @ mu), mu)


def _exhaustive_active_set(Q: np.ndarray, r: np.ndarray, slack: float) -> np.ndarray | None:
    """μ of :func:`_dual_active_set` by trying the active sets, smallest first (up to 2^k
    systems): the fallback. None if rounding leaves no set meeting the KKT conditions."""
    k = len(r)
    single = Q * np.maximum(r, 0.0)[None, :] >= r[:, None] - slack  # one row active (Q_jj = 1)
    for j in np.flatnonzero((r > 0) & single.all(axis=0))[:1]:
        mu = np.zeros(k)
        mu[j] = r[j]
        return mu
    for size in range(2, k + 1):
        for S in combinations(range(k), size):
            idx = list(S)
            Q_S = Q[np.ix_(idx, idx)]
            mu_S = np.linalg.lstsq(Q_S, r[idx], rcond=None)[0]
            if np.any(mu_S < 0) or np.abs(Q_S @ mu_S - r[idx]).max() > slack:
                continue
            mu = np.zeros(k)
            mu[idx] = mu_S
            if np.all(Q @ mu >= r - slack):
                return mu
    return None


def _dual_active_set(Q: np.ndarray, r: np.ndarray, slack: float) -> np.ndarray | None:
    """μ (k,) ≥ 0 minimising ½ μᵀQμ − rᵀμ (the dual of the programme of :func:`_min_distance`,
    Q = G Gᵀ (k, k) positive semi-definite) by the active-set method of Lawson and Hanson's
    NNLS on its normal equations: a row joins where the KKT conditions are most violated, the
    free μ solve Q_PP μ_P = r_P, and a step that would make one negative stops where it reaches
    0 (that row leaves). Exact in finitely many steps; a handful for k ≤ 7 rows, where an
    exhaustive search solves up to 2^k systems. None if rounding leaves the KKT conditions
    unmet (the caller then searches)."""
    k = len(r)
    mu = np.zeros(k)
    free = np.zeros(k, dtype=bool)
    for _ in range(3 * k):
        w = r - Q @ mu  # −∇: where a row is needed
        w[free] = -np.inf
        j = int(np.argmax(w))
        if w[j] <= slack:
            break
        free[j] = True
        for _ in range(k):
            idx = np.flatnonzero(free)
            z = np.zeros(k)
            z[idx] = np.linalg.lstsq(Q[np.ix_(idx, idx)], r[idx], rcond=None)[0]
            if np.all(z[idx] > 0):
                mu = z
                break
            neg = idx[z[idx] <= 0]
            alpha = np.min(mu[neg] / (mu[neg] - z[neg]))
            mu = mu + alpha * (z - mu)
            free &= mu > 0
            mu[~free] = 0.0
    if (
        np.all(mu >= 0)
        and np.all(Q @ mu >= r - slack)
        and np.all(np.abs((Q @ mu - r)[mu > 0]) <= slack)
    ):
        return mu
    return None
