"""The identification's parameter covariance: the noise correlation the low-pass leaves between the decimated
samples, against the filter applied to unit impulses, and the covariance against the Cramer-Rao bound of the raw
(white-noise) samples."""

from __future__ import annotations

import numpy as np

from pantomon_core.method.identification import (
    _FreeResponseFit,
    fit_samples,
    free_response_accel,
    identify,
    residual_correlation_information,
)
from pantomon_core.model.params import PantographParams
from pantomon_core.signals import lowpass_taps


def test_noise_correlation_of_the_fitted_samples_is_the_filters() -> None:
    """``Jw' R Jw`` against ``Jw' W A A' W Jw``, ``A`` the map from the raw samples to the fitted ones, found by
    passing each raw sample's unit impulse through :func:`fit_samples` (mirror ends included: the end of the
    recording within the filter's reach is left out, as a recording cut while moving has it)."""
    rate, n = 200.0, 700
    t = np.arange(n) / rate
    noise = np.array([0.01, 0.03])
    half = lowpass_taps(rate, 20.0).shape[0] // 2
    drop = (half + 1) / rate
    data = fit_samples(t, np.zeros((n, 2)), noise, rate, drop_end_s=drop)
    m = data.t_s.shape[0]
    a = np.zeros((m, n))
    for k in range(n):
        impulse = np.zeros((n, 2))
        impulse[k, 0] = 1.0
        a[:, k] = fit_samples(t, impulse, noise, rate, drop_end_s=drop).accel_mps2[:, 0]
    assert np.count_nonzero(data.filtered) > 50 and np.count_nonzero(~data.filtered) > 5
    rng = np.random.default_rng(3)
    jw = rng.standard_normal((m, 2, 5))
    expected = np.zeros((5, 5))
    for d in range(2):
        wa = data.weight[:, d, None] * a * noise[d]  # the weighted samples' noise from unit raw noise
        r = wa @ wa.T
        assert np.allclose(np.diag(r), 1.0)  # each sample weighted by its own noise
        expected += jw[:, d, :].T @ r @ jw[:, d, :]
    found = residual_correlation_information(jw, data, np.ones(m, bool))
    np.testing.assert_allclose(found, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # independent samples (no filter known) are what the fit's weights alone would say
    white = residual_correlation_information(jw, type(data)(data.t_s, data.accel_mps2, data.noise_std_mps2,
                                                            data.weight), np.ones(m, bool))
    np.testing.assert_allclose(white, np.einsum("nda,ndb->ab", jw, jw))


def test_covariance_is_the_cramer_rao_bound_of_the_raw_samples() -> None:
    """1 kHz, 0.02 m/s^2 white noise: the fit of the low-passed, decimated samples is efficient, so its covariance
    is the Cramer-Rao bound of the raw samples (all nine unknowns; the four parameters' block), not less: taking
    the decimated samples as independent (``(J' J)^-1``) would be about 1.2 times too small."""
    p = PantographParams()
    rate, noise = 1000.0, np.array([0.02, 0.02])
    t = np.arange(0.0, 8.0, 1.0 / rate)
    x0 = (0.02, 0.0205)
    accel = free_response_accel(p, x0, t)
    fit = identify(fit_samples(t, accel, noise, rate), p, x0)
    skip = 20  # the fit leaves out the first 20 ms after the release
    raw = _FreeResponseFit(p, t[skip:], max(x0), noise)
    _, jac = raw.evaluate(np.array(fit.solution), t.shape[0] - skip, jacobian=True)
    assert jac is not None
    jw = jac / noise[None, :, None]
    crb = np.linalg.inv(np.einsum("nda,ndb->ab", jw, jw))[:4, :4]
    ratio = np.diag(fit.relative_cov) / np.diag(crb)
    assert np.all(ratio > 0.99) and np.all(ratio < 1.06), ratio
    # the whole matrix, not only its diagonal: the generalised eigenvalues
    eig = np.linalg.eigvals(np.linalg.solve(crb, fit.relative_cov)).real
    assert np.all(eig > 0.98) and np.all(eig < 1.08), eig


def test_noise_correlation_of_unevenly_spaced_samples() -> None:
    """The general path (samples not evenly decimated: here every third filtered one left out) against the dense
    ``Jw' R Jw`` with ``R`` from the filter's autocorrelation; the evenly spaced prefix takes the per-lag path and
    agrees with the same reference."""
    rate, n = 200.0, 700
    t = np.arange(n) / rate
    data = fit_samples(t, np.zeros((n, 2)), np.array([0.01, 0.03]), rate)
    taps = np.asarray(data.taps)
    size, half = taps.shape[0], taps.shape[0] // 2
    acf = np.correlate(taps, taps, "full")[size - 1:] / float(np.sum(taps ** 2))
    m = data.t_s.shape[0]
    rng = np.random.default_rng(5)
    for use in (np.arange(m) % 3 != 1, data.t_s <= 2.0):
        jw = rng.standard_normal((int(np.count_nonzero(use)), 2, 4))
        q, lp = data.sample_index[use], data.filtered[use]
        r = np.zeros((q.shape[0], q.shape[0]))
        for a in range(q.shape[0]):
            for b in range(q.shape[0]):
                dq = abs(int(q[a] - q[b]))
                if lp[a] and lp[b]:
                    r[a, b] = acf[dq] if dq < size else 0.0
                elif lp[a] != lp[b]:
                    r[a, b] = taps[half + int(q[b] - q[a]) * (1 if lp[a] else -1)] / np.sqrt(np.sum(taps ** 2)) \
                        if dq <= half else 0.0
                else:
                    r[a, b] = float(a == b)
        expected = sum(jw[:, d, :].T @ r @ jw[:, d, :] for d in range(2))
        found = residual_correlation_information(jw, data, use)
        np.testing.assert_allclose(found, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
