"""The whole inverse through the structured solver (`least_squares`) against the same
problem solved by the general sparse LU (`reference_solver`)."""

import numpy as np
import pytest

from glider_adcp_nav.estimators import inverse
from glider_adcp_nav.simulation import load_scenario, simulate_dive

from reference_solver import reference_solve

EPS = np.finfo(float).eps


def _fields(sol):
    out = {"ttw_scale": np.array([sol.ttw_scale, sol.ttw_heading_offset_rad,
                                  sol.diagnostics.get("ttw_scale_std", 0.0)])}
    for p in sol.profiles:
        for f in ("velocity_east_m_s", "velocity_north_m_s", "std_east_m_s", "std_north_m_s"):
            out[f"{p.label}.{f}"] = getattr(p, f)
    for f in ("east_m", "north_m", "east_std_m", "north_std_m", "velocity_otg_east_m_s",
              "velocity_otg_north_m_s", "velocity_ttw_east_m_s"):
        out[f] = getattr(sol.track, f)
    return out


@pytest.mark.parametrize("two_profiles, robust, fit_scale, part_nodes", [
    (True, True, True, None), (True, False, True, None), (False, True, True, None),
    (False, False, False, None), (True, True, True, 12), (False, False, True, 12)])
def test_structured_inverse_equals_sparse_lu_inverse(two_profiles, robust, fit_scale,
                                                     part_nodes, monkeypatch):
    """The whole inverse (values and std of profiles, track and TTW scale) through the
    structured solve equals the general sparse LU of the stacked real system (east,
    north, scale) on a small dive, IRLS iteration by iteration; also with the chain cut
    into parts of 12 nodes (separators in the dense block)."""
    if part_nodes is not None:
        monkeypatch.setattr(inverse, "PART_NODES", part_nodes)
    record = simulate_dive(load_scenario("realtime_subset"), 4).record
    config = inverse.InverseConfig(robust=robust, fit_ttw_scale=fit_scale)
    new = inverse._solve(record, config, two_profiles)
    old = inverse._solve(record, config, two_profiles, reference_solve)
    assert new.diagnostics["robust_iterations"] == old.diagnostics["robust_iterations"]
    assert new.diagnostics["downweighted_cells"] == old.diagnostics["downweighted_cells"]
    # Tolerance from the conditioning: the scaled normal matrix has condition number
    # kappa ~ 1e9-1e10 (absolute positions known to metres, node-to-node steps to 1 cm),
    # so two backward-stable factorisations in different orders agree to ~kappa * eps
    # relative (measured 0.1-0.3 kappa eps); 2 kappa eps keeps a margin while a wrong
    # term (sign, missing row, wrong Woodbury update) is orders of magnitude larger.
    s = inverse.inverse_system(record, config, two_profiles=two_profiles).problem
    a = s.design.toarray() / s.sigma[:, None]
    normal = a.T @ a
    d = 1.0 / np.sqrt(np.diag(normal))
    eig = np.linalg.eigvalsh(normal * d[:, None] * d[None, :])
    rel = 2.0 * eig[-1] / eig[0] * EPS
    assert rel < 1e-5  # the premise of the tolerance: not a degenerate system
    # the separators cut the chain (the bottom pair with two profiles, and the pieces')
    from glider_adcp_nav.estimators.least_squares import chain_parts
    parts = chain_parts(s.normal_equations().chain_band)
    k = inverse.inverse_system(record, config, two_profiles=two_profiles).n_nodes
    assert len(parts) == (int(two_profiles) + 1 if part_nodes is None else
                          pytest.approx(k / part_nodes, abs=2))
    a_f, b_f = _fields(new), _fields(old)
    for key in a_f:
        scale = np.nanmax(np.abs(b_f[key]))
        np.testing.assert_allclose(a_f[key], b_f[key], atol=rel * scale, rtol=0,
                                   err_msg=key)
