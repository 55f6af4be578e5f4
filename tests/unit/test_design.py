"""Known answers from Table I and the certificate of Prop. 4.3 (eq. 17 and its sharp form)."""

import numpy as np
import pytest

from lagav_env import paper
from lagav_env.certificate import barrier, certify, lyapunov, size_alpha
from lagav_env.control.packing import nbar_paper, nbar_valid


def test_table_i_derived_values():
    params = paper.table_i()
    assert params.nbar_paper == nbar_paper(6, 4, 2) == 6
    assert params.nbar_valid == nbar_valid(6, 4, 2) == 12
    np.testing.assert_allclose(params.eps, 0.5)
    np.testing.assert_allclose(params.eta, 50.0)
    # Table I prints mubar to two decimals: 71.43 N (odd agents), 57.14 N (even agents)
    assert np.round(params.mubar[0::2], 2).tolist() == [71.43] * 6
    assert np.round(params.mubar[1::2], 2).tolist() == [57.14] * 6


def test_valid_packing_lowers_mubar():
    params = paper.table_i(packing="valid")
    # min(Nbar_valid, N - 1) = min(12, 11) = 11: mubar = 500 / 12 and 400 / 12
    np.testing.assert_allclose(params.mubar[:2], [500 / 12, 400 / 12])
    np.testing.assert_allclose(params.mubar, params.mubar_valid)


def test_eq17_fails_for_table_i_by_the_measured_amount():
    cert = certify(paper.section_vi())
    assert barrier(paper.table_i()) == pytest.approx((6 + 5.5) / 2 - 4)
    assert cert.kinetic_part == pytest.approx(0.924, abs=5e-4)
    assert cert.eq17.lhs == pytest.approx(12 * 0.688 + 0.924, abs=5e-4)
    assert cert.eq17.margin == pytest.approx(1.75 - 9.18, abs=5e-4)
    assert not cert.eq17.holds and not cert.sharp.holds
    assert "eq. (17)" in cert.failed_premises
    assert "mubar from a valid neighbour bound" in cert.failed_premises
    assert "initial separation >= R" not in cert.failed_premises
    assert not cert.collision_free


def test_sharp_form_uses_actual_V0():
    scenario = paper.section_vi()
    state = scenario.initial_state()
    cert = certify(scenario)
    assert cert.sharp.lhs == pytest.approx(lyapunov(scenario.params, state.q, state.v, state.qo))
    # V^o(0) < alpha and V^a(0) = 0 (starts >= R apart), so V(0) < the eq. (17) left side
    assert cert.sharp.lhs < cert.eq17.lhs


def test_alpha_at_equality_is_table_value_over_ten():
    # the alpha that makes (17) an equality is (1.75 - 0.924) / 12 = 0.0688
    assert size_alpha(paper.section_vi(), margin=0.0) == pytest.approx(0.0688, abs=1e-4)


@pytest.mark.parametrize("form", ["eq17", "sharp"])
def test_sized_alpha_certifies_paper_packing(form):
    alpha = size_alpha(paper.section_vi(), form=form, margin=0.1)
    cert = certify(paper.section_vi(alpha=alpha))
    inequality = cert.eq17 if form == "eq17" else cert.sharp
    assert inequality.holds
    assert inequality.lhs == pytest.approx(0.9 * inequality.rhs, rel=1e-6)
    # the actuation bound still rests on eq. (15) as printed: not certified
    assert not cert.collision_free


def test_sized_alpha_certifies_valid_packing():
    scenario = paper.section_vi(packing="valid")
    with pytest.raises(ValueError, match=r"kinetic part 1\.5840 alone exceeds"):
        size_alpha(scenario, margin=0.1)
    alpha = size_alpha(scenario, margin=0.05)
    cert = certify(paper.section_vi(alpha=alpha, packing="valid"))
    assert cert.collision_free and cert.actuation_bounded
    assert cert.failed_premises == ()


def test_certificate_reports_close_start_and_fast_start():
    base = paper.section_vi(alpha=0.001, packing="valid")
    q0 = base.q0.copy()
    q0[1] = q0[0] + [5.0, 0.0]  # 5 m < R apart
    v0 = base.v0.copy()
    v0[2] = [60.0, 0.0]  # faster than eta = 50 m/s
    from dataclasses import replace

    cert = certify(replace(base, q0=q0, v0=v0))
    assert "initial separation >= R" in cert.failed_premises
    assert "initial speeds <= eta" in cert.failed_premises
    assert not cert.collision_free


def test_eta0_bounds_are_checked():
    scenario = paper.section_vi()
    with pytest.raises(ValueError, match="eta0 must be 12 finite"):
        certify(scenario, eta0=np.ones(3))
    cert = certify(scenario, eta0=np.ones(12))  # below the actual 2 m/s
    assert "initial speeds <= eta0" in cert.failed_premises


def test_size_alpha_rejects_bad_form_and_margin():
    with pytest.raises(ValueError, match="form must be"):
        size_alpha(paper.section_vi(), form="bogus")
    with pytest.raises(ValueError, match="margin must lie in"):
        size_alpha(paper.section_vi(), margin=1.5)
