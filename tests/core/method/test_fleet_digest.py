"""The baseline digest a fleet store records: it changes with everything a judgement depends on."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pantomon_core.method.baseline import as_matrix, model_baseline
from pantomon_core.method.fleet_judgement import baseline_digest


def test_baseline_digest_changes_with_each_covariance_and_not_with_the_provenance() -> None:
    base = model_baseline(unit_spread=0.02)
    digest = baseline_digest(base)
    assert digest == baseline_digest(model_baseline(unit_spread=0.02))  # the creation time is not hashed
    assert baseline_digest(replace(base, provenance={"source": "elsewhere"})) == digest
    cov = base.covariance_matrix
    # the same spreads (diagonal) with other correlations: judged differently, so another digest
    other_corr = cov.copy()
    other_corr[0, 1] = other_corr[1, 0] = 0.5 * cov[0, 1]
    changed = {
        "covariance": replace(base, covariance=as_matrix(other_corr)),
        "mean_covariance": replace(base, mean_covariance=as_matrix(1e-6 * np.eye(4))),
        "spread_uncertainty": replace(base, spread_uncertainty=as_matrix(1e-5 * np.eye(4))),
    }
    digests = {name: baseline_digest(b) for name, b in changed.items()}
    for name, b in changed.items():
        assert b.param_spread == base.param_spread, name
        assert digests[name] != digest, name
    assert len(set(digests.values())) == len(digests)
