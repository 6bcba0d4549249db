"""The output scale chosen by simulated outcome on the validation split (``network calibrate
--from-eval``, ``network.cli.choose_scale``) and the registry's ``network_x<s>`` sources."""

import pytest

from tmd_torque.network.cli import choose_scale
from tmd_torque.torques.registry import SCALED_NETWORK, scaled_network_name

SHA = "ab" * 32


def _stats(n, hold, tight):
    return {"n": n, "frac_hold_at_f_g": hold, "frac_tight_hold": tight,
            "f_prime_minus_f_g_n": {"q50": 0.5}, "translation_mm": {"q90": 2.0},
            "rotation_deg": {"q90": 3.0}}


def _summary(rows, opt_hold=0.9, n=100, sha=SHA):
    methods = {"optimizer": _stats(n, opt_hold, 0.5)}
    ids = {}
    for s, hold, tight in rows:
        name = scaled_network_name("network", s)
        methods[name] = _stats(n, hold, tight)
        ids[name] = f"weights sha256 {sha}, output scale {s!r}"
    methods["network_observed_x1.00"] = _stats(n, 0.99, 0.99)  # never chosen: observed
    return {"methods": methods, "source_ids": ids}


def test_the_best_tight_hold_share_among_scales_that_hold_enough():
    # hold >= 0.9 - 0.05 = 0.85: 1.10 (0.86) and 1.30 (0.92) qualify; 1.00 has the best share
    # but holds 0.80; among the two, 1.10 has the larger share
    cal = choose_scale(_summary([(1.0, 0.80, 0.60), (1.1, 0.86, 0.50), (1.3, 0.92, 0.40)]), SHA)
    assert cal["output_scale"] == pytest.approx(1.1)
    assert [c["output_scale"] for c in cal["candidates"]] == [1.0, 1.1, 1.3]
    # a wider margin admits 1.00
    assert choose_scale(_summary([(1.0, 0.80, 0.6), (1.1, 0.86, 0.5)]), SHA,
                        hold_margin=0.1)["output_scale"] == pytest.approx(1.0)
    # ties: the smaller scale
    assert choose_scale(_summary([(1.2, 0.9, 0.5), (1.1, 0.9, 0.5)]), SHA)["output_scale"] \
        == pytest.approx(1.1)


def test_none_holds_enough_takes_the_one_holding_most():
    cal = choose_scale(_summary([(1.0, 0.5, 0.6), (1.5, 0.7, 0.2)]), SHA)
    assert cal["output_scale"] == pytest.approx(1.5) and "holding most" in cal["rule"]


def test_refuses_other_weights_missing_optimizer_or_unfinished():
    with pytest.raises(ValueError, match="other weights"):
        choose_scale(_summary([(1.0, 0.9, 0.5)], sha="cd" * 32), SHA)
    summ = _summary([(1.0, 0.9, 0.5)])
    del summ["methods"]["optimizer"]
    with pytest.raises(ValueError, match="optimizer"):
        choose_scale(summ, SHA)
    summ = _summary([(1.0, 0.9, 0.5), (1.2, 0.9, 0.5)])
    summ["methods"]["network_x1.20"]["n"] = 40
    with pytest.raises(ValueError, match="different numbers"):
        choose_scale(summ, SHA)
    # errors are records: the optimizer's 2 grasps without torques are the same 100 grasps
    summ["methods"]["network_x1.20"]["n"] = 100
    summ["methods"]["optimizer"].update(n=98, n_error=2)
    assert choose_scale(summ, SHA)["output_scale"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="no network_x"):
        choose_scale({"methods": {"optimizer": _stats(10, 0.9, 0.5)}}, SHA)


def test_scaled_source_names():
    assert scaled_network_name("network", 1.15) == "network_x1.15"
    assert scaled_network_name("network-observed", 1.0) == "network_observed_x1.00"
    m = SCALED_NETWORK.match("network_observed_x1.25")
    assert m and m.group(1) == "network_observed" and float(m.group(2)) == 1.25
    assert SCALED_NETWORK.match("network_x") is None
    assert SCALED_NETWORK.match("optimizer_x1") is None


def test_scaled_network_source_serves_the_scale():
    pytest.importorskip("torch")
    from tmd_torque.torques import get_torque_source

    src = get_torque_source("network_x1.15")
    assert src.name == "network_x1.15" and src.net.output_scale == pytest.approx(1.15)
    assert "output scale 1.15" in src.identity
    plain = get_torque_source("network")
    assert plain.net.sha256 == src.net.sha256
    # the same network, its output times 1.15 instead of the card's scale
    import numpy as np

    from tmd_torque.network.model import pose_features
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID

    rng = np.random.default_rng(0)
    sdf = rng.uniform(-0.01, 0.01, DEFAULT_GRID.shape).astype(np.float32)
    pf = pose_features(np.array([0.0, 0.0, 0.12]), np.array([0.0, 0.0, 0.0, 1.0]))
    q = np.full(12, 0.3)
    a = src.net.predict(sdf, pf, q, 3.0).tau_nm
    b = plain.net.predict(sdf, pf, q, 3.0).tau_nm
    np.testing.assert_allclose(a, b * 1.15 / plain.net.output_scale, rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="outside"):
        get_torque_source("network_x9.00")
    with pytest.raises(ValueError, match="unknown torque source"):
        get_torque_source("network_y1.00")
