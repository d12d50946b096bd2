"""Gaussian Bayes classifier road / non-road on window features (paper §4.5).

Each class i has a mean m_i, covariance C_i and prior p(α_i); the discriminant is the log of the
Gaussian density times the prior:

    g_i(x) = −½ log|C_i| − ½ (x − m_i)ᵀ C_i⁻¹ (x − m_i) + log p(α_i)

``quadratic`` keeps each class's covariance; ``linear`` pools them (C_0 = C_1) and, as the paper
states, assumes equiprobable classes, so the quadratic term cancels and g_1 − g_0 is linear in x.
"""

from __future__ import annotations

import math

import numpy as np

ROAD, NONROAD = 1, 0

_EYES: dict[tuple[int, float], np.ndarray] = {}  # reg·I per (dimension, reg): built once, not per frame
_ONES: dict[int, np.ndarray] = {}


def _ones(n: int) -> np.ndarray:
    """A cached vector of n ones (read only)."""
    v = _ONES.get(n)
    if v is None:
        v = _ONES[n] = np.ones(n)
        v.flags.writeable = False
    return v


def inverse(a: np.ndarray) -> np.ndarray:
    """Inverse of a small square float64 matrix (regularised, so never singular here). OpenCV's LU
    call costs a sixth of ``np.linalg.inv``'s dispatch on a 2x2 to 5x5, and the tracker inverts a
    few of these every frame; a test checks it against numpy."""
    import cv2

    return cv2.invert(np.ascontiguousarray(a, dtype=np.float64), flags=cv2.DECOMP_LU)[1]


def log_det(a: np.ndarray) -> float:
    """log |a| of a small symmetric positive-definite matrix."""
    import cv2

    return float(np.log(cv2.determinant(np.ascontiguousarray(a, dtype=np.float64))))


class GaussianBayes:
    def __init__(self, kind: str, regularisation: float) -> None:
        if kind not in ("linear", "quadratic"):
            raise ValueError(f"classifier kind must be 'linear' or 'quadratic', got {kind!r}")
        self.kind = kind
        self.reg = float(regularisation)
        self.means: np.ndarray | None = None  # (2, D): index 0 non-road, 1 road
        self.covs: np.ndarray | None = None  # (2, D, D)
        self.priors = np.array([0.5, 0.5])
        self._cache: tuple | None = None
        # the compiled kernels (forkpilot.vision.kernels) when the tracker runs them: the linear
        # discriminant and the separation of more than two features then come from one call each
        self.kern = None

    @property
    def fitted(self) -> bool:
        return self.means is not None

    def copy(self) -> "GaussianBayes":
        other = GaussianBayes(self.kind, self.reg)
        other.kern = self.kern
        if self.fitted:
            other.set_stats(self.means.copy(), self.covs.copy(), self.priors.copy())
        return other

    def set_stats(self, means: np.ndarray, covs: np.ndarray, priors: np.ndarray) -> None:
        self.means, self.covs, self.priors = means, covs, priors
        self._cache = None
        self._separation: float | None = None

    @staticmethod
    def class_stats(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # a column sum by a BLAS product: numpy's reduction along the long axis of an (N, 2..5)
        # array costs several times more
        m = _ones(len(x)) @ x / len(x)
        d = x - m
        return m, (d.T @ d) / max(len(x) - 1, 1)

    @staticmethod
    def two_class_stats(x: np.ndarray, road: np.ndarray, n1: int) -> tuple[np.ndarray, np.ndarray]:
        """Means (2, D) and unbiased covariances (2, D, D) of the non-road and road samples in a
        few whole-array calls (the per-frame adaptation runs this on every frame). The class
        means are subtracted before the products, so the result equals :meth:`class_stats`."""
        n = len(road)
        w1 = road.astype(x.dtype)
        s1 = w1 @ x
        means = np.empty((2, x.shape[1]))
        np.divide(_ones(n) @ x - s1, n - n1, out=means[0])
        np.divide(s1, n1, out=means[1])
        d = x - means.take(road.astype(np.intp), axis=0)  # each sample minus its own class mean
        c1 = (d.T * w1) @ d
        covs = np.empty((2,) + c1.shape)
        np.subtract(d.T @ d, c1, out=covs[0])
        covs[0] /= max(n - n1 - 1, 1)
        np.divide(c1, max(n1 - 1, 1), out=covs[1])
        return means, covs

    def fit(self, x: np.ndarray, road: np.ndarray, min_samples: int = 2, rate: float = 1.0) -> bool:
        """Re-estimate from samples ``x`` (N, D) labelled ``road`` (N,) bool, blended with the
        previous statistics at ``rate`` (1 = replace). Returns False (statistics unchanged) when a
        class has fewer than ``min_samples`` samples."""
        n1 = int(road.sum())
        n0 = len(road) - n1
        if n1 < min_samples or n0 < min_samples:
            return False
        means, covs = self.two_class_stats(x, road, n1)
        priors = np.array([n0 / len(road), n1 / len(road)])
        if self.fitted and rate < 1.0:
            # (1 − rate)·old + rate·new, in place on the new arrays
            means *= rate
            means += (1 - rate) * self.means
            covs *= rate
            covs += (1 - rate) * self.covs
            priors *= rate
            priors += (1 - rate) * self.priors
        self.set_stats(means, covs, priors)
        return True

    def successor(self) -> "GaussianBayes":
        """A classifier that starts from this one's statistics without copying them: every update
        (:meth:`fit`, :meth:`set_stats`) replaces the arrays rather than writing into them."""
        other = GaussianBayes(self.kind, self.reg)
        other.kern = self.kern
        if self.fitted:
            other.set_stats(self.means, self.covs, self.priors)
        return other

    def blended(self, other: "GaussianBayes", rate: float) -> "GaussianBayes":
        """Statistics (1 − rate)·self + rate·other, as a new classifier."""
        out = GaussianBayes(self.kind, self.reg)
        out.kern = self.kern
        out.set_stats((1 - rate) * self.means + rate * other.means, (1 - rate) * self.covs + rate * other.covs, (1 - rate) * self.priors + rate * other.priors)
        return out

    def _eye(self) -> np.ndarray:
        d = self.means.shape[1]
        eye = _EYES.get((d, self.reg))
        if eye is None:
            eye = _EYES[(d, self.reg)] = self.reg * np.eye(d)
        return eye

    def _linear2(self) -> tuple | None:
        """The linear discriminant of two features in closed form on Python floats (the paper's R
        and P): the 2x2 inverse that OpenCV's LU call computes for a 2x2, without a dozen numpy
        calls on 2-element arrays. None when the pooled matrix is singular."""
        (p0, p1), ((a0, b0), (e0, d0)), ((a1, b1), (e1, d1)) = self.priors.tolist(), *self.covs.tolist()
        (m00, m01), (m10, m11) = self.means.tolist()
        a, b, e, d = p0 * a0 + p1 * a1 + self.reg, p0 * b0 + p1 * b1, p0 * e0 + p1 * e1, p0 * d0 + p1 * d1 + self.reg
        det = a * d - b * e
        if not (det > 0.0 and math.isfinite(det)):
            return None
        det = 1.0 / det
        dm0, dm1 = m10 - m00, m11 - m01
        w0 = d * det * dm0 - b * det * dm1
        w1 = -e * det * dm0 + a * det * dm1
        return "linear", np.array([w0, w1]), -0.5 * (w0 * (m10 + m00) + w1 * (m11 + m01))

    def _prepared(self) -> tuple:
        if self._cache is None:
            if self.kind == "linear" and self.means.shape[1] == 2:
                self._cache = self._linear2()
                if self._cache is not None:
                    return self._cache
            if self.kind == "linear" and self.kern is not None:
                w = np.empty(self.means.shape[1])
                k = self.kern.linear_discriminant(self.means, self.covs, self.priors, self.reg, w)
                self._cache = ("linear", w, k)
                return self._cache
            eye = self._eye()
            if self.kind == "linear":
                pooled = self.priors[0] * self.covs[0] + self.priors[1] * self.covs[1] + eye
                m0, m1 = self.means
                inv = inverse(pooled)
                w = inv @ (m1 - m0)
                # m1ᵀ C⁻¹ m1 − m0ᵀ C⁻¹ m0 = (m1 − m0)ᵀ C⁻¹ (m1 + m0), C⁻¹ symmetric
                k = -0.5 * float(w @ (m1 + m0))
                self._cache = ("linear", w, k)
            else:
                covs = self.covs + eye
                invs = np.stack([inverse(covs[0]), inverse(covs[1])])
                logdets = np.array([log_det(covs[0]), log_det(covs[1])])
                k = -0.5 * logdets + np.log(np.clip(self.priors, 1e-6, None))
                self._cache = ("quadratic", invs, k)
        return self._cache

    def score(self, x: np.ndarray) -> np.ndarray:
        """g_road(x) − g_nonroad(x) for x (..., D): positive means road."""
        c = self._prepared()
        if c[0] == "linear":
            return x @ c[1] + c[2]
        invs, k = c[1], c[2]
        d0 = x - self.means[0]
        d1 = x - self.means[1]
        q0 = np.einsum("...i,ij,...j->...", d0, invs[0], d0)
        q1 = np.einsum("...i,ij,...j->...", d1, invs[1], d1)
        return 0.5 * (q0 - q1) + (k[1] - k[0])

    def separation(self) -> float:
        """Bhattacharyya distance between the two class Gaussians (0 = indistinguishable)."""
        if self._separation is None:
            self._separation = self._bhattacharyya()
        return self._separation

    def _bhattacharyya(self) -> float:
        if self.means.shape[1] == 2:
            # two features: the 2x2 determinants and the quadratic form in closed form
            r = self.reg
            ((a0, b0), (e0, d0)), ((a1, b1), (e1, d1)) = self.covs.tolist()
            (m00, m01), (m10, m11) = self.means.tolist()
            a0, d0, a1, d1 = a0 + r, d0 + r, a1 + r, d1 + r
            a, b, e, d = 0.5 * (a0 + a1), 0.5 * (b0 + b1), 0.5 * (e0 + e1), 0.5 * (d0 + d1)
            det, det0, det1 = a * d - b * e, a0 * d0 - b0 * e0, a1 * d1 - b1 * e1
            if det > 0.0 and det0 > 0.0 and det1 > 0.0:
                dm0, dm1 = m10 - m00, m11 - m01
                quad = (d * dm0 * dm0 - (b + e) * dm0 * dm1 + a * dm1 * dm1) / det
                return 0.125 * quad + 0.5 * (math.log(det) - 0.5 * (math.log(det0) + math.log(det1)))
        if self.kern is not None:
            return float(self.kern.bhattacharyya(self.means, self.covs, self.reg))
        eye = self._eye()
        c0, c1 = self.covs[0] + eye, self.covs[1] + eye
        c = 0.5 * (c0 + c1)
        dm = self.means[1] - self.means[0]
        term1 = 0.125 * dm @ inverse(c) @ dm
        term2 = 0.5 * (log_det(c) - 0.5 * (log_det(c0) + log_det(c1)))
        return float(term1 + term2)
