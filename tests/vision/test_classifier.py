"""Gaussian Bayes discriminants against closed forms."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vision.classifier import GaussianBayes, inverse, log_det


def _fit(kind, rng, cov0, cov1, n=4000):
    x0 = rng.multivariate_normal([0.2, 0.3], cov0, n)
    x1 = rng.multivariate_normal([0.6, 0.5], cov1, n)
    c = GaussianBayes(kind, 1e-12)
    c.fit(np.vstack([x0, x1]), np.r_[np.zeros(n, bool), np.ones(n, bool)])
    return c


def test_linear_boundary_is_the_midpoint_for_equal_covariances(rng):
    cov = np.array([[0.01, 0.0], [0.0, 0.01]])
    c = _fit("linear", rng, cov, cov)
    mid = 0.5 * (c.means[0] + c.means[1])
    assert abs(c.score(mid[None])[0]) < 1e-6
    # w = C^-1 (m1 - m0): the score grows along the mean difference at the closed-form rate
    pooled = 0.5 * (c.covs[0] + c.covs[1])
    w = np.linalg.solve(pooled, c.means[1] - c.means[0])
    step = 0.01 * np.array([1.0, 0.0])
    assert np.isclose(c.score((mid + step)[None])[0], w @ step, rtol=1e-3)


def test_quadratic_equals_linear_when_covariances_and_priors_are_equal(rng):
    cov = np.array([[0.02, 0.005], [0.005, 0.01]])
    c = GaussianBayes("quadratic", 1e-12)
    c.set_stats(np.array([[0.2, 0.3], [0.6, 0.5]]), np.stack([cov, cov]), np.array([0.5, 0.5]))
    lin = GaussianBayes("linear", 1e-12)
    lin.set_stats(c.means, c.covs, c.priors)
    x = rng.uniform(0, 1, (50, 2))
    assert np.allclose(c.score(x), lin.score(x), atol=1e-8)


def test_quadratic_score_is_the_log_density_ratio(rng):
    from scipy.stats import multivariate_normal

    c0 = np.array([[0.02, 0.0], [0.0, 0.01]])
    c1 = np.array([[0.005, 0.002], [0.002, 0.004]])
    c = GaussianBayes("quadratic", 1e-12)
    means = np.array([[0.2, 0.3], [0.6, 0.5]])
    c.set_stats(means, np.stack([c0, c1]), np.array([0.3, 0.7]))
    x = rng.uniform(0, 1, (20, 2))
    ref = np.log(0.7) + multivariate_normal(means[1], c1).logpdf(x) - np.log(0.3) - multivariate_normal(means[0], c0).logpdf(x)
    assert np.allclose(c.score(x), ref, atol=1e-6)


def test_bhattacharyya_closed_form_one_dimension():
    c = GaussianBayes("quadratic", 1e-15)
    c.set_stats(np.array([[0.0], [1.0]]), np.array([[[0.04]], [[0.04]]]), np.array([0.5, 0.5]))
    assert np.isclose(c.separation(), 1.0 / (8 * 0.04))


def test_fit_refuses_a_class_with_too_few_samples(rng):
    c = GaussianBayes("linear", 1e-6)
    x = rng.uniform(0, 1, (10, 2))
    assert not c.fit(x, np.r_[np.ones(9, bool), np.zeros(1, bool)], min_samples=2)
    assert not c.fitted


def test_two_class_stats_equal_the_per_class_sample_statistics(rng):
    """The one-pass statistics of the per-frame adaptation against numpy's mean and np.cov."""
    x = rng.normal(size=(384, 4)) * [0.1, 0.3, 0.05, 1.0] + [0.5, 1.0, 0.3, 0.1]
    road = rng.random(384) < 0.3
    means, covs = GaussianBayes.two_class_stats(x, road, int(road.sum()))
    for k, sel in ((0, ~road), (1, road)):
        assert np.allclose(means[k], x[sel].mean(axis=0), atol=1e-12)
        assert np.allclose(covs[k], np.cov(x[sel], rowvar=False), atol=1e-12)


def test_linear_score_constant_matches_the_textbook_form(rng):
    """k = −½(m1ᵀC⁻¹m1 − m0ᵀC⁻¹m0) with the pooled C, evaluated directly."""
    x = rng.normal(size=(200, 3))
    road = np.arange(200) < 80
    x[road] += [1.0, -0.5, 0.2]
    c = GaussianBayes("linear", 1e-4)
    assert c.fit(x, road)
    pooled = c.priors[0] * c.covs[0] + c.priors[1] * c.covs[1] + 1e-4 * np.eye(3)
    inv = np.linalg.inv(pooled)
    m0, m1 = c.means
    ref = x @ (inv @ (m1 - m0)) - 0.5 * (m1 @ inv @ m1 - m0 @ inv @ m0)
    assert np.allclose(c.score(x), ref, atol=1e-9)


@given(st.integers(2, 6), st.integers(0, 2**32 - 1))
@settings(max_examples=40, deadline=None)
def test_small_matrix_inverse_and_log_det_equal_numpy(d, seed):
    a = np.random.default_rng(seed).normal(size=(d, d + 3))
    spd = a @ a.T + 1e-4 * np.eye(d)
    assert np.allclose(inverse(spd) @ spd, np.eye(d), atol=1e-8)
    assert np.allclose(inverse(spd), np.linalg.inv(spd), rtol=1e-8, atol=1e-8)
    assert np.isclose(log_det(spd), np.linalg.slogdet(spd)[1], rtol=1e-10, atol=1e-10)


def test_adaptation_blend_is_the_weighted_mean_of_old_and_new_statistics(rng):
    """fit(rate) gives (1 − rate)·old + rate·new for means, covariances and priors."""
    x = rng.normal(size=(384, 2))
    road = rng.random(384) < 0.4
    old = GaussianBayes("linear", 1e-4)
    old.fit(x[::-1] * 2.0 + 1.0, road, 2)
    new = old.successor()
    assert new.fit(x, road, 2, rate=0.7)
    m, c = GaussianBayes.two_class_stats(x, road, int(road.sum()))
    assert np.allclose(new.means, 0.3 * old.means + 0.7 * m, atol=1e-13)
    assert np.allclose(new.covs, 0.3 * old.covs + 0.7 * c, atol=1e-13)
    assert np.allclose(new.priors, 0.3 * old.priors + 0.7 * np.array([1 - road.mean(), road.mean()]), atol=1e-13)
    assert not np.allclose(old.means, new.means)  # the successor did not write into its parent


def test_road_prior_classifier_is_fitted_on_the_seed_and_its_farthest_windows(rng):
    """The road prior's statistics equal numpy's mean and np.cov of the bottom-centre seed (road)
    and of the nonroad_fraction of other windows farthest from it in Mahalanobis distance."""
    from forkpilot.vision.pipeline import VergeTracker

    tracker = VergeTracker("left", "paper")
    feats = rng.normal(size=(12, 32, 2)) * [0.1, 0.2] + [0.4, 0.9]
    c = tracker._prior_classifier(feats)
    x = feats.reshape(-1, 2)
    seed = tracker.prior.ravel()
    m, cov = x[seed].mean(axis=0), np.cov(x[seed], rowvar=False)
    d = x[~seed] - m
    maha = np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov + tracker.config.classifier.regularisation * np.eye(2)), d)
    k = int(round(tracker.config.prior.nonroad_fraction * (~seed).sum()))
    far = x[~seed][np.argsort(-maha)[:k]]
    assert np.allclose(c.means, [far.mean(axis=0), m], atol=1e-12)
    assert np.allclose(c.covs, [np.cov(far, rowvar=False), cov], atol=1e-12)
    assert np.allclose(c.priors, [k / (k + seed.sum()), seed.sum() / (k + seed.sum())])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_two_feature_closed_forms_equal_the_matrix_forms(seed):
    """The 2-feature linear discriminant and Bhattacharyya distance (closed forms on floats)
    against the same quantities from numpy's inverse and log-determinant."""
    r = np.random.default_rng(seed)
    c = GaussianBayes("linear", 1e-4)
    a = r.normal(size=(2, 2, 2)) * r.uniform(0.01, 0.5)
    covs = a @ a.transpose(0, 2, 1)
    means = r.normal(size=(2, 2))
    p1 = r.uniform(0.1, 0.9)
    c.set_stats(means, covs, np.array([1 - p1, p1]))
    pooled = (1 - p1) * covs[0] + p1 * covs[1] + 1e-4 * np.eye(2)
    w = np.linalg.inv(pooled) @ (means[1] - means[0])
    k = -0.5 * (means[1] @ np.linalg.inv(pooled) @ means[1] - means[0] @ np.linalg.inv(pooled) @ means[0])
    x = r.normal(size=(7, 2))
    assert np.allclose(c.score(x), x @ w + k, rtol=1e-8, atol=1e-8)
    c0, c1 = covs[0] + 1e-4 * np.eye(2), covs[1] + 1e-4 * np.eye(2)
    cm = 0.5 * (c0 + c1)
    dm = means[1] - means[0]
    ref = 0.125 * dm @ np.linalg.inv(cm) @ dm + 0.5 * (np.linalg.slogdet(cm)[1] - 0.5 * (np.linalg.slogdet(c0)[1] + np.linalg.slogdet(c1)[1]))
    assert np.isclose(c.separation(), ref, rtol=1e-9, atol=1e-9)
