"""Weighted recursive least squares with exponential forgetting for the verge x = a·y² + b·y + c
(paper §4.6, its three update equations).

With φ(t) the 3xN regressor of the N verge points of a frame (rows 1, y, y²), W their weights and λ
the forgetting factor:

a) prediction        ŷ(t) = φᵀ(t) θ(t−1)
b) covariance        P(t) = (1/λ) [P(t−1) − P(t−1) φ (λ W⁻¹ + φᵀ P(t−1) φ)⁻¹ φᵀ P(t−1)]
c) state             θ(t) = θ(t−1) + P(t) φ W (y(t) − ŷ(t))

With W = I these are exactly the paper's equations. They minimise
Σ_k λ^(t−k) Σ_i w_ki (x_ki − φ_kiᵀθ)² + λ^t (θ − θ0)ᵀ P0⁻¹ (θ − θ0), which the tests check against a
batch weighted least-squares solution.

Interpretation: the state is kept in normalised rows s = (y − 180) / 60 (the active zone maps to
s ∈ [−1, 1]) so that P is well conditioned in float64; this is a fixed linear change of variables
of the paper's (c, b, a), which :meth:`VergeRLS.coeffs` converts back to pixel rows.
"""

from __future__ import annotations

import numpy as np

ROW_CENTRE = 180.0
ROW_SCALE = 60.0
_STRAIGHT_ROW = np.array([[0.0], [0.0], [1.0]])  # regressor of the pseudo-measurement α = 0


def regressor(y: np.ndarray) -> np.ndarray:
    """φ (3, N) in normalised rows: (1, s, s²)."""
    s = (np.asarray(y, dtype=float) - ROW_CENTRE) / ROW_SCALE
    phi = np.empty((3,) + s.shape)
    phi[0] = 1.0
    phi[1] = s
    np.multiply(s, s, out=phi[2])
    return phi


def theta_to_coeffs(theta: np.ndarray) -> tuple[float, float, float]:
    """Normalised state (γ, β, α) -> pixel-row coefficients (a, b, c) of x = a·y² + b·y + c."""
    g, bt, al = np.asarray(theta, dtype=float).tolist()
    y0, k = ROW_CENTRE, ROW_SCALE
    a = al / (k * k)
    b = bt / k - 2.0 * y0 * al / (k * k)
    c = g - bt * y0 / k + al * y0 * y0 / (k * k)
    return a, b, c


def coeffs_to_theta(a: float, b: float, c: float) -> np.ndarray:
    y0, k = ROW_CENTRE, ROW_SCALE
    al = a * k * k
    bt = (b + 2.0 * a * y0) * k
    g = a * y0 * y0 + b * y0 + c
    return np.array([g, bt, al])


class VergeRLS:
    """The tracker's state θ = (c, b, a) (normalised rows) and its covariance P."""

    def __init__(self, forgetting: float, initial_variance: tuple[float, float, float]) -> None:
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting}")
        self.forgetting = float(forgetting)
        self.p0 = np.diag(np.asarray(initial_variance, dtype=float))
        # the compiled kernels (forkpilot.vision.kernels) when the tracker runs them: a block
        # update in one call (kernels.rls_update), the numpy form when its Cholesky solve fails
        self.kern = None
        self.reset()

    def reset(self, theta: np.ndarray | None = None) -> None:
        self.theta = np.zeros(3) if theta is None else np.asarray(theta, dtype=float).copy()
        self.P = self.p0.copy()
        self.updates = 0

    def predict(self, y: np.ndarray) -> np.ndarray:
        """Equation (a): x predicted at rows y [px]."""
        return regressor(y).T @ self.theta

    def update(self, y: np.ndarray, x: np.ndarray, w: np.ndarray | None = None, forgetting: float | None = None, straight_weight: float = 0.0, phi: np.ndarray | None = None) -> None:
        """One frame's block of points (rows y, columns x [px], weights w > 0): equations (a)-(c).

        ``straight_weight`` > 0 adds the pseudo-measurement α = 0 (regressor row (0, 0, 1)) with
        that weight to the block. Interpretation: a straight verge on flat ground projects to a
        straight image line, so a bend must be supported by the points; unlike the P0 prior, which
        forgetting erases after a few frames, this prior is renewed in every frame. It penalises
        a bend as one point would whose residual is the bend's sagitta over the zone, |α| px.

        ``phi``, when given, is :func:`regressor` of ``y`` already computed by the caller."""
        y = np.asarray(y, dtype=float)
        n = len(y)
        if n == 0:
            return
        lam = self.forgetting if forgetting is None else float(forgetting)
        if self.kern is not None:
            theta, P = np.empty(3), np.empty((3, 3))
            pts = np.ascontiguousarray(regressor(y) if phi is None else phi, dtype=float)
            wts = np.ones(n) if w is None else np.ascontiguousarray(w, dtype=float)
            if self.kern.rls_update(pts, np.ascontiguousarray(x, dtype=float), wts, float(straight_weight), lam, self.theta, self.P, theta, P):
                self.theta, self.P = theta, P
                self.updates += 1
                return
        m = n + 1 if straight_weight > 0 else n
        # the block's regressor, targets and weights, the pseudo-measurement last
        if m == n and phi is not None:
            xb = np.array(x, dtype=float)  # a copy: it becomes the weighted residual below
            wb = np.ones(n) if w is None else np.maximum(w, 1e-6)
        else:
            given = phi
            phi = np.empty((3, m))
            phi[:, :n] = given if given is not None else regressor(y)
            xb = np.empty(m)
            xb[:n] = x
            wb = np.empty(m)
            if w is None:
                wb[:n] = 1.0
            else:
                np.maximum(w, 1e-6, out=wb[:n])
            if m > n:
                phi[:, n] = _STRAIGHT_ROW[:, 0]
                xb[n] = 0.0
                wb[n] = float(straight_weight)
        P = self.P
        x_hat = phi.T @ self.theta  # (a)
        pphi = P @ phi
        s = phi.T @ pphi
        pphi_t = np.ascontiguousarray(pphi.T)
        s.ravel()[:: m + 1] += lam / wb  # λ W⁻¹ + φᵀ P φ without building the diagonal matrix (s is contiguous: a view)
        # P φ S⁻¹ (S symmetric positive definite); OpenCV's Cholesky solve has a fraction of
        # np.linalg.solve's per-call cost on these 4x4 to 13x13 blocks
        import cv2

        ok, sol = cv2.solve(s, pphi_t, flags=cv2.DECOMP_CHOLESKY)
        if not ok:
            sol = np.linalg.lstsq(s, pphi_t, rcond=None)[0]
        P = P - sol.T @ pphi_t  # (b)
        P /= lam
        P += P.T  # numpy buffers the overlapping transpose
        P *= 0.5
        self.P = P
        xb -= x_hat
        xb *= wb
        self.theta = self.theta + P @ (phi @ xb)  # (c)
        self.updates += 1

    def constrain(self, g: np.ndarray, upper: float) -> bool:
        """Enforce the linear inequality gᵀθ ≤ ``upper`` on the state; returns whether it was active.

        When violated, θ moves to θ − P g (gᵀθ − upper) / (gᵀ P g), the minimiser of the RLS cost
        (whose Hessian is P⁻¹ up to a positive factor) on the boundary gᵀθ = upper: the equality
        constrained least-squares solution, which a test checks against the KKT system of the batch
        problem. P is left as it is, so the constraint does not make the track overconfident."""
        g = np.asarray(g, dtype=float)
        v = float(g @ self.theta)
        if not v > upper:
            return False
        pg = self.P @ g
        self.theta = self.theta - pg * ((v - upper) / float(g @ pg))
        return True

    def coeffs(self) -> tuple[float, float, float]:
        return theta_to_coeffs(self.theta)
