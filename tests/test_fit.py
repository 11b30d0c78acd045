"""inverse._fit: the calibration, fit and refit stages (their composition into ``identify``: test_identify)."""

from types import SimpleNamespace

import numpy as np
import pytest

import inverse
from inverse._fit import released_elements


def test_refit_releases_the_found_zones_widened_by_the_margin():
    f = np.ones(10)
    f[3:5] = 0.7
    f[9] = 0.9

    def problem(l1, n_lines=1):
        return SimpleNamespace(sparsity=inverse.Regularisation(l1=l1).sparsity(10 * n_lines),
                               natural_from_free=lambda z: z, factors=lambda nat: nat, n_lines=n_lines)

    released = released_elements(problem(50.0), f, threshold=0.05)
    np.testing.assert_array_equal(np.flatnonzero(released), [1, 2, 3, 4, 5, 6, 7, 8, 9])
    assert released_elements(problem(0.0), f, threshold=0.05) is None  # no sparsity weight: nothing to refit
    assert released_elements(problem(50.0), np.ones(10), threshold=0.05) is None  # no zone
    # A loss the prior shrank below the zone threshold is released from half of it on, not below.
    shrunk = np.ones(10)
    shrunk[5] = 1.0 - 0.6 * 0.05
    np.testing.assert_array_equal(np.flatnonzero(released_elements(problem(50.0), shrunk, threshold=0.05)),
                                  [3, 4, 5, 6, 7])
    shrunk[5] = 1.0 - 0.4 * 0.05
    assert released_elements(problem(50.0), shrunk, threshold=0.05) is None
    # Two girders of a grillage: each zone widens along its own girder, never into the next one.
    two = np.ones(20)
    two[9], two[10] = 0.7, 0.7
    released = released_elements(problem(50.0, n_lines=2), two, threshold=0.05)
    np.testing.assert_array_equal(np.flatnonzero(released), [7, 8, 9, 10, 11, 12])



def test_calibration_needs_nuisance_unknowns(small_problem):
    with pytest.raises(ValueError, match="problem: has no vehicle or road unknowns to calibrate"):
        inverse.calibrate(small_problem)
    with pytest.raises(ValueError, match="problem: must be an inverse.Problem"):
        inverse.fit("problem")
