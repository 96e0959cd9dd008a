"""compare_over_seeds against hand-computed paired t intervals."""

import numpy as np
import pytest
from scipy import stats

from vpdr.evaluate.seeds import compare_over_seeds, compare_runs


def test_paired_interval_matches_the_t_formula():
    # differences 1, 2, 3: mean 2, sd 1, se 1/sqrt(3); t_{0.95, 2} = 2.919986
    ref = {0: 10.0, 1: 20.0, 2: 30.0}
    var = {0: 11.0, 1: 22.0, 2: 33.0}
    c = compare_over_seeds(var, ref)
    half = 2.919986 / np.sqrt(3)
    assert c["n_seeds"] == 3 and c["seeds"] == "0 1 2"
    assert c["mean_diff"] == pytest.approx(2.0)
    assert (c["diff_lo"], c["diff_hi"]) == pytest.approx((2 - half, 2 + half), abs=1e-5)
    assert c["verdict"] == "worse" and c["n_worse"] == 3
    # one-sided p of t = 2 / (1 / sqrt(3)) with 2 df
    assert c["p_worse"] == pytest.approx(stats.t.sf(2 * np.sqrt(3), 2), rel=1e-9)


def test_pairing_removes_what_a_seed_shares():
    # seeds 20 deg apart, the variant 1 deg worse on every one (+- 0.1): told apart only when paired
    ref = {0: 10.0, 1: 30.0, 2: 50.0, 3: 20.0}
    var = {0: 11.1, 1: 30.9, 2: 51.0, 3: 21.0}
    c = compare_over_seeds(var, ref)
    assert c["verdict"] == "worse" and c["p_worse"] < 0.01
    assert c["p_worse_welch"] > 0.4


def test_within_the_noise_and_better_and_scores():
    ref = {0: 10.0, 1: 12.0, 2: 11.0}
    assert compare_over_seeds({0: 12.0, 1: 11.0, 2: 11.5}, ref)["verdict"] == "not told apart"
    assert compare_over_seeds({0: 8.0, 1: 10.1, 2: 8.9}, ref)["verdict"] == "better"
    # a score (higher is better): lower values are worse
    c = compare_over_seeds({0: 0.5, 1: 0.61, 2: 0.4}, {0: 0.9, 1: 0.95, 2: 0.85}, lower_is_better=False)
    assert c["verdict"] == "worse" and c["n_worse"] == 3 and c["p_worse"] < 0.05


def test_unpaired_seeds_and_no_spread():
    # only seeds in both count; one seed is too few for an interval
    c = compare_over_seeds({0: 12.0, 5: 1.0}, {0: 10.0, 1: 3.0})
    assert c["n_seeds"] == 1 and c["verdict"] == "too few seeds" and np.isnan(c["diff_lo"])
    # the same difference on every seed: exact, no t statistic
    c = compare_over_seeds({0: 12.0, 1: 14.0}, {0: 10.0, 1: 12.0})
    assert (c["diff_lo"], c["diff_hi"], c["verdict"], c["p_worse"]) == (2.0, 2.0, "worse", 0.0)
    # Welch still compares the two groups: means 13 and 11, each sd sqrt(2): t = 2 / sqrt(2) on 2 df
    assert c["p_worse_welch"] == pytest.approx(stats.t.sf(np.sqrt(2), 2), rel=1e-6)


def test_unpaired_runs_match_welchs_formula():
    # variant runs 9, 10, 11, 12 (mean 10.5, var 5/3), reference 6, 8 (mean 7, var 2)
    a, b = [9.0, 10.0, 11.0, 12.0], [6.0, 8.0]
    se = np.sqrt(5 / 3 / 4 + 2 / 2)
    # Welch-Satterthwaite degrees of freedom
    df = se**4 / ((5 / 3 / 4) ** 2 / 3 + (2 / 2) ** 2 / 1)
    c = compare_runs(a, b)
    half = stats.t.ppf(0.95, df) * se
    assert (c["n_variant"], c["n_reference"]) == (4, 2) and c["mean_diff"] == pytest.approx(3.5)
    assert (c["diff_lo"], c["diff_hi"]) == pytest.approx((3.5 - half, 3.5 + half), rel=1e-9)
    assert c["p_worse"] == pytest.approx(stats.t.sf(3.5 / se, df), rel=1e-9)
    assert c["p_better"] == pytest.approx(1 - c["p_worse"], rel=1e-9)
    # the interval (-0.11, 7.11) just reaches zero: two reference runs are too few to tell 3.5 deg apart
    assert c["diff_lo"] < 0 < c["diff_hi"] and c["verdict"] == "not told apart"
    # a score: the variant's lower values are worse; overlapping runs are not told apart
    c = compare_runs([0.5, 0.55, 0.52], [0.9, 0.92, 0.88], lower_is_better=False)
    assert c["verdict"] == "worse" and c["p_worse"] < 0.01
    assert compare_runs([9.0, 11.0, 10.0], [10.5, 9.5, 10.2])["verdict"] == "not told apart"
    assert compare_runs([9.0], [10.0, 11.0])["verdict"] == "too few runs"
