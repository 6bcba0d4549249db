"""The torque network (tmd_torque.network): inputs, the F_g scaling, training on a small set,
checkpoint resume after kill -9, weights that are checked on load, export to the runtimes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from tmd_torque.network import cli as net_cli
from tmd_torque.network.model import CONFIGS, NetConfig, TorqueNet, make_x, pose_features
from tmd_torque.network.runtime import RUNTIMES, NetworkPredictor, make_runtime
from tmd_torque.network.train import LOSSES, TrainConfig, TrainData, accuracy, make_loss, predict
from tmd_torque.network.weights import WeightsError, load_weights, save_weights


def test_cli_choices_match_the_code():
    assert net_cli.NETS == tuple(sorted(CONFIGS))
    assert net_cli.RUNTIME_CHOICES == RUNTIMES
    assert net_cli.LOSS_CHOICES == LOSSES


def test_losses_against_an_independent_computation():
    """``tau``: the mean over labels and joints of (tau_hat - tau)^2; ``unit`` / ``linear``: the
    same divided by F_g^2 / F_g, times the training loads' mean F_g^2 / F_g (loops, float64)."""
    rng = np.random.default_rng(3)
    pred, tau = rng.normal(0, 1, (7, 12)), rng.normal(0, 1, (7, 12))
    f_g = rng.uniform(0.1, 20, 7)
    f_train = rng.uniform(0.1, 20, 50)
    t = lambda a: torch.tensor(a, dtype=torch.float64)  # noqa: E731
    for kind, p in (("tau", 0), ("linear", 1), ("unit", 2)):
        scale = sum(f ** p for f in f_train) / len(f_train)
        want = scale * sum((pred[i, j] - tau[i, j]) ** 2 / f_g[i] ** p
                           for i in range(7) for j in range(12)) / 84
        got = float(make_loss(kind, f_train)(t(pred), t(tau), t(f_g)))
        assert got == pytest.approx(want, rel=1e-12), kind
    # a grasp's labels at two loads with one unit-load target: under ``unit`` each weighs the
    # same, under ``tau`` by F_g^2
    u_hat, u = rng.normal(0, 1, 12), rng.normal(0, 1, 12)
    f = np.array([0.5, 10.0])
    per = {k: float(make_loss(k, [1.0])(t(f[:, None] * u_hat[None]), t(f[:, None] * u[None]),
                                        t(f))) for k in LOSSES}
    e = float(np.mean((u_hat - u) ** 2))
    assert per["unit"] == pytest.approx(e) and per["tau"] == pytest.approx(e * (0.25 + 100) / 2)
    assert per["linear"] == pytest.approx(e * (0.5 + 10) / 2)
    with pytest.raises(ValueError):
        TrainConfig(loss="l1")
    for bad in ([], [0.0, 1.0], [np.nan]):
        with pytest.raises(ValueError):
            make_loss("unit", bad)


def test_pose_features_are_sign_and_yaw_invariant_and_match_an_independent_computation():
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = Rotation.random(random_state=rng)
        p = rng.normal(0, 0.1, 3)
        f = pose_features(p, R.as_quat())
        # independent: gravity (0,0,-1) and the object origin, expressed in the hand frame
        T_oh = np.eye(4)
        T_oh[:3, :3], T_oh[:3, 3] = R.as_matrix(), p
        T_ho = np.linalg.inv(T_oh)
        assert np.allclose(f[:3], T_ho[:3, :3] @ [0, 0, -1], atol=1e-12)
        assert np.allclose(f[3:], T_ho[:3, 3], atol=1e-12)
        assert np.allclose(pose_features(p, -R.as_quat()), f)  # q and -q: one rotation
        yaw = Rotation.from_euler("z", rng.uniform(0, 6.3))
        assert np.allclose(pose_features(yaw.apply(p), (yaw * R).as_quat()), f, atol=1e-12)
    # a different tilt changes the features
    assert not np.allclose(pose_features(p, Rotation.from_euler("x", 0.3).as_quat()), f)


def test_output_is_f_g_times_the_head_and_normalisation_is_inside():
    torch.manual_seed(0)
    m = TorqueNet(CONFIGS["cpu"]).eval()
    m.set_normalisation(np.linspace(0, 1, 19), np.linspace(1, 2, 19))
    sdf = torch.randn(2, 1, 48, 48, 48)
    x = torch.from_numpy(make_x(np.zeros((2, 6)), np.zeros((2, 12)), [2.0, 2.0]))
    with torch.no_grad():
        y = m(sdf, x)
        z = m.encoder(sdf)
        xn = (x - m.head.x_mean) / m.head.x_std
        ref = x[:, -1:] * m.head.mlp(torch.cat([z, xn], 1))
    assert torch.allclose(y, ref)
    x0 = x.clone()
    x0[:, -1] = 0.0
    with torch.no_grad():
        assert torch.all(m(sdf, x0) == 0)  # no load, no torque


def _synthetic_data(n_grids=24, per_grid=4, seed=0) -> TrainData:
    """Labels that depend on the grid (a blob's position) and on F_g: learnable."""
    rng = np.random.default_rng(seed)
    ex = np.full((n_grids, 48, 48, 48), 255, np.uint8)
    centres = rng.integers(8, 40, (n_grids, 3))
    for g, c in enumerate(centres):
        ex[g, c[0] - 6:c[0] + 6, c[1] - 6:c[1] + 6, c[2] - 6:c[2] + 6] = 0
    gi = np.repeat(np.arange(n_grids), per_grid)
    f = rng.uniform(0.5, 8.0, len(gi))
    x = make_x(rng.normal(size=(len(gi), 6)), rng.normal(size=(len(gi), 12)), f)
    w = (centres[gi] - 24) / 16.0
    tau = (f[:, None] * 0.05 * np.concatenate([w, w, w, w], axis=1)).astype(np.float32)
    n = len(gi)
    return TrainData(ex, ex.copy(), np.ones(n_grids, bool), gi, x, tau,
                     np.array([f"o{g}" for g in gi]), np.full(n, "box"), np.ones(n, bool), "h")


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_small_training_lowers_the_loss():
    torch.manual_seed(0)
    data = _synthetic_data()
    cfg = NetConfig(name="tiny", channels=(2, 4, 4, 4), feature_dim=16, head_width=32,
                    head_layers=2)
    m = TorqueNet(cfg)
    m.set_normalisation(data.x_raw.mean(0), data.x_raw.std(0))
    before = accuracy(predict(m, data, False), data.tau_nm)["mae_nm"]
    opt = torch.optim.Adam(m.parameters(), 3e-3)
    rng = np.random.default_rng(0)
    from tmd_torque.network.train import batch_grids

    m.train()
    for _ in range(150):
        idx = rng.integers(0, data.n, 32)
        loss = torch.mean((m(batch_grids(data, idx, np.zeros(32, bool)),
                             torch.from_numpy(data.x_raw[idx])) - torch.from_numpy(
                                 data.tau_nm[idx])) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = accuracy(predict(m, data, False), data.tau_nm)["mae_nm"]
    assert after < 0.5 * before


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    torch.manual_seed(1)
    m = TorqueNet(CONFIGS["cpu"])
    m.set_normalisation(np.zeros(19), np.ones(19))
    base = tmp_path_factory.mktemp("w") / "net"
    save_weights(m, base, {"note": "test weights (random)"})
    return base


def test_weights_round_trip_and_corruption_is_refused(weights, tmp_path):
    import shutil

    m, card = load_weights(weights)
    assert card["config"]["name"] == "cpu" and len(card["sha256"]) == 64
    bad = tmp_path / "bad"
    for mutate, match in (
        (lambda st, js: st.write_bytes(st.read_bytes()[:1000]), "SHA-256"),      # truncated
        (lambda st, js: st.write_bytes(b"\0" + st.read_bytes()[1:]), "SHA-256"),  # flipped
        (lambda st, js: st.unlink(), "not found"),                                 # missing
        (lambda st, js: js.write_text("{"), "corrupt"),                            # bad card
        (lambda st, js: js.write_text(json.dumps({**json.loads(js.read_text()),
                                                  "config": {"channels": [1, 2, 3, 4]}})),
         "cannot load"),
    ):
        for suffix in (".safetensors", ".json"):
            shutil.copyfile(weights.with_suffix(suffix), bad.with_suffix(suffix))
        mutate(bad.with_suffix(".safetensors"), bad.with_suffix(".json"))
        with pytest.raises(WeightsError, match=match) as exc:
            load_weights(bad)
        assert str(bad.name) in str(exc.value)


def test_runtimes_agree_with_torch(weights):
    m, _ = load_weights(weights)
    rng = np.random.default_rng(0)
    sdf = rng.uniform(-1, 1, (1, 1, 48, 48, 48)).astype(np.float32)
    x = make_x(rng.normal(size=(1, 6)), rng.normal(size=(1, 12)), [4.0])
    with torch.no_grad():
        ref = m(torch.from_numpy(sdf), torch.from_numpy(x)).numpy()
    assert np.abs(ref).max() > 1e-4
    for name in RUNTIMES:
        rt = make_runtime(m, name)
        out = rt.run_head(rt.encode(sdf), x)
        assert np.max(np.abs(out - ref)) <= 1e-4, name


def test_predictor_caches_the_encoder(weights):
    net = NetworkPredictor(weights)
    sdf = np.full((48, 48, 48), 0.03, np.float32)
    sdf[20:28, 20:28, 20:28] = -0.01
    a = net.predict(sdf, np.zeros(6), np.zeros(12), 3.0)
    assert a.encoder_ran
    b = net.predict(sdf, np.zeros(6), np.zeros(12), 6.0)
    assert not b.encoder_ran
    with torch.no_grad():  # the cached encoding gives what the whole model gives
        ref = net.model(torch.from_numpy(sdf[None, None] / 0.03),
                        torch.from_numpy(make_x(np.zeros(6), np.zeros(12), [6.0]))).numpy()[0]
    assert np.allclose(b.tau_nm, ref, atol=1e-5)
    sdf2 = sdf.copy()
    sdf2[0, 0, 0] = -0.02
    assert net.predict(sdf2, np.zeros(6), np.zeros(12), 3.0).encoder_ran
    with pytest.raises(ValueError, match="shape"):
        net.predict(np.zeros((40, 48, 48), np.float32), np.zeros(6), np.zeros(12), 3.0)
    bad = sdf.copy()
    bad[1, 1, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        net.predict(bad, np.zeros(6), np.zeros(12), 3.0)


def _write_tiny_dataset(ds: Path) -> None:
    """A label dataset on disk in the generator's format, with synthetic labels (fast)."""
    from tmd_torque.data.generate import FORMAT, shard_bytes, write_manifest
    from tmd_torque.data.labels import LABEL_FIELDS

    (ds / "labels").mkdir(parents=True)
    (ds / "sdf").mkdir()
    objects = {}
    rng = np.random.default_rng(0)
    for k, sp in enumerate(["train"] * 4 + ["val"] * 2):
        oid = f"proc-{k}"
        G, K = 3, 4
        gi = np.repeat(np.arange(G), K)
        L = len(gi)
        a = {f: np.zeros(0) for f in LABEL_FIELDS}
        quat = Rotation.random(G, random_state=rng).as_quat()
        a.update(object_id=np.array(oid), object_spec=np.array("box:0.05,0.05,0.1"),
                 split=np.array(sp), family=np.array("box"), config_json=np.array("{}"),
                 q_closed_rad=rng.uniform(0, 1, (G, 12)), p_hand_object_m=rng.normal(0, .1, (G, 3)),
                 quat_xyzw_object_hand=quat, f_g_max_n=np.full(G, 20.0),
                 label_grasp=gi.astype(np.int32), f_g_n=rng.uniform(0.1, 10, L),
                 tau_nm=rng.uniform(-0.5, 0.5, (L, 12)), status=np.full(L, "optimal"),
                 held=np.ones(L, bool), sim_verified=np.ones(L, bool),
                 grasp_status=np.full(G, "ok"), summary_json=np.array("{}"),
                 grasps_json=np.array("[]"))
        data = shard_bytes(a)
        (ds / "labels" / f"{oid}.npz").write_bytes(data)
        codes = rng.integers(0, 256, (G, 48, 48, 48)).astype(np.uint8)
        np.savez_compressed(ds / "sdf" / f"{oid}.npz", exact=codes, observed=codes,
                            has_observed=np.array(True))
        import hashlib

        objects[oid] = {"status": "done", "split": sp, "family": "box",
                        "shard": f"labels/{oid}.npz", "sha256": hashlib.sha256(data).hexdigest(),
                        "spec": "box:0.05,0.05,0.1", "n_labels": L}
    write_manifest(ds, {"format": FORMAT, "version": 1, "label_config": {}, "objects": objects})


def _train_cmd(ds: Path, run: Path, steps: int) -> list[str]:
    return [sys.executable, "-m", "tmd_torque.cli", "network", "train", "--data", str(ds),
            "--out", str(run), "--steps", str(steps), "--eval-every", "10", "--threads", "1",
            "--batch", "8"]


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_train_kill_9_then_resume_continues_from_the_checkpoint(tmp_path):
    ds, run = tmp_path / "ds", tmp_path / "run"
    _write_tiny_dataset(ds)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(_train_cmd(ds, run, 400), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while not (run / "checkpoint.pt").is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert (run / "checkpoint.pt").is_file(), "no checkpoint within 300 s"
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    ck = torch.load(run / "checkpoint.pt", weights_only=True)
    step0 = int(ck["step"])
    assert 10 <= step0 < 400
    out = subprocess.run(_train_cmd(ds, run, step0 + 20), env=env, capture_output=True,
                         text=True, timeout=600)
    # another step count is another configuration: refused, the checkpoint kept
    assert out.returncode != 0 and "another training configuration" in out.stderr
    out = subprocess.run(_train_cmd(ds, run, 400), env=env, capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads((run / "metrics.json").read_text())
    assert doc["step"] == 400 and doc["finished"]
    steps = [h["step"] for h in doc["history"]]
    assert steps == sorted(set(steps)) and steps[-1] == 400  # no step validated twice
    assert (run / "training_curve.png").stat().st_size > 1000
    load_weights(run / "best")  # the best weights load with their hash


def test_float16_storage_halves_the_file_and_loads_as_float32(weights, tmp_path):
    m, _ = load_weights(weights)
    save_weights(m, tmp_path / "half", {"note": "fp16"}, dtype=torch.float16)
    half, card = load_weights(tmp_path / "half")
    assert card["stored_dtype"] == "torch.float16"
    assert (tmp_path / "half.safetensors").stat().st_size < 0.55 * weights.with_suffix(
        ".safetensors").stat().st_size
    for (k, a), b in zip(m.state_dict().items(), half.state_dict().values(), strict=True):
        assert b.dtype == torch.float32, k
        assert torch.equal(b, a.half().float()), k  # exactly the float16 rounding


def test_calibrated_output_scale_is_applied_and_bounded(weights, tmp_path):
    import shutil

    from tmd_torque.network.runtime import output_scale

    base = tmp_path / "cal"
    for suffix in (".safetensors", ".json"):
        shutil.copyfile(weights.with_suffix(suffix), base.with_suffix(suffix))
    sdf = np.full((48, 48, 48), 0.03, np.float32)
    sdf[18:30, 18:30, 18:30] = -0.01
    raw = NetworkPredictor(base).predict(sdf, np.zeros(6), np.zeros(12), 3.0).tau_nm
    card = json.loads(base.with_suffix(".json").read_text())
    card["calibration"] = {"output_scale": 1.25}
    base.with_suffix(".json").write_text(json.dumps(card))
    assert output_scale(card) == 1.25
    cal = NetworkPredictor(base).predict(sdf, np.zeros(6), np.zeros(12), 3.0).tau_nm
    np.testing.assert_allclose(cal, 1.25 * raw, rtol=1e-6)
    for bad in (7.0, float("nan"), "x"):
        card["calibration"] = {"output_scale": bad}
        base.with_suffix(".json").write_text(json.dumps(card))
        with pytest.raises(WeightsError):
            NetworkPredictor(base)


def test_several_datasets_are_concatenated_with_their_grids(tmp_path):
    """load_data over [A, B]: A's samples then B's, every label still paired with its own grid
    (B's grid indices offset by A's grid count); the hash is another one; an unknown split is
    an error, not an empty set."""
    from tmd_torque.network.train import load_data

    a, b = tmp_path / "ds_a", tmp_path / "ds_b"
    _write_tiny_dataset(a)
    _write_tiny_dataset(b)
    one = load_data(a, ("train",))
    both = load_data([a, b], ("train",))
    assert both.n == 2 * one.n and len(both.sdf_exact) == 2 * len(one.sdf_exact)
    np.testing.assert_array_equal(both.tau_nm, np.concatenate([one.tau_nm, one.tau_nm]))
    np.testing.assert_array_equal(both.sdf_exact[both.grasp], np.concatenate(
        [one.sdf_exact[one.grasp], one.sdf_exact[one.grasp]]))
    assert both.dataset_hash != one.dataset_hash
    assert load_data([a], ("train",)).dataset_hash == one.dataset_hash
    with pytest.raises(ValueError, match="no usable samples"):
        load_data([a, b], ("test",))


def test_split_head_equals_the_head_graph(weights):
    """runtime.SplitHead (first layer's grid term cached per grid) against model.head on the
    same (z, x): several inputs per bound z, and a re-bind for another grid."""
    from tmd_torque.network.runtime import SplitHead

    m, _ = load_weights(weights)
    sh = SplitHead(m)
    with pytest.raises(RuntimeError, match="before bind"):
        sh.run(np.zeros(19, np.float32))
    rng = np.random.default_rng(1)
    for _ in range(2):
        z = np.maximum(rng.normal(size=(1, m.cfg.feature_dim)), 0).astype(np.float32)
        sh.bind(z)
        for _ in range(5):
            x = make_x(rng.normal(size=(1, 6)), rng.normal(size=(1, 12)),
                       [rng.uniform(0.1, 20)])
            with torch.no_grad():
                ref = m.head(torch.from_numpy(z), torch.from_numpy(x)).numpy()[0]
            assert np.abs(ref).max() > 1e-4
            np.testing.assert_allclose(sh.run(x[0]), ref, atol=1e-5)
    with pytest.raises(ValueError, match="features"):
        sh.bind(np.zeros(7, np.float32))


def test_dropout_is_training_only_and_old_cards_build_the_same_net():
    """Dropout modules act in train mode only: in eval mode the net equals the SplitHead's
    Linear-ReLU evaluation; a config without ``dropout`` (cards written before it) builds the
    net without them, with the same parameter names."""
    from dataclasses import replace

    from tmd_torque.network.runtime import SplitHead

    base = CONFIGS["cpu"]
    d = base.to_dict()
    d.pop("dropout")
    assert NetConfig.from_dict(d) == base
    assert not any(isinstance(m, torch.nn.Dropout) for m in TorqueNet(base).modules())
    with pytest.raises(ValueError):
        replace(base, dropout=1.0)
    torch.manual_seed(4)
    m = TorqueNet(replace(base, dropout=0.3))
    assert sum(isinstance(k, torch.nn.Dropout) for k in m.modules()) == base.head_layers
    m.set_normalisation(np.zeros(19), np.ones(19))
    sdf = torch.rand(2, 1, 48, 48, 48) * 2 - 1
    x = torch.from_numpy(make_x(np.ones((2, 6)), np.full((2, 12), 0.3), [2.0, 5.0]))
    with torch.no_grad():
        m.eval()
        ref = m(sdf, x).numpy()
        z = m.encoder(sdf).numpy()
        m.train()
        noisy = m(sdf, x).numpy()
    assert np.abs(noisy - ref).max() > 1e-4
    h = SplitHead(m)
    for i in range(2):
        h.bind(z[i])
        np.testing.assert_allclose(h.run(x[i].numpy()), ref[i], atol=1e-5)


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_ema_run_keeps_the_averaged_weights_and_resumes_bit_identically(tmp_path):
    """With ``ema`` the kept weights are the average (one update per step), not the last
    weights; a run stopped by its wall-time budget and rerun ends with the same model and average,
    bit for bit, as one uninterrupted run (dropout's random draws included)."""
    from tmd_torque.network.train import CKPT, train

    ds = tmp_path / "ds"
    _write_tiny_dataset(ds)
    cfg = TrainConfig(net="cpu", steps=60, batch=8, eval_every=60, threads=1, dropout=0.2,
                      ema=0.9)
    train(ds, tmp_path / "a", cfg, progress=False)
    # the subnormal flush of the training is not left on in the process
    assert float(torch.tensor([1e-40]) * 1.0) > 0.0
    a = torch.load(tmp_path / "a" / CKPT, weights_only=True)
    assert int(a["ema"]["n_averaged"]) == 60
    best, card = load_weights(tmp_path / "a" / "best")
    assert card["train_config"]["ema"] == 0.9 and card["config"]["dropout"] == 0.2
    for k, v in best.state_dict().items():
        torch.testing.assert_close(v, a["ema"]["module." + k], rtol=0, atol=0)
    assert any(not torch.equal(v, a["model"][k]) for k, v in best.state_dict().items())
    doc = train(ds, tmp_path / "b", cfg, progress=False, max_wall_s=0.05)
    assert 1 <= doc["step"] < 60 and not doc["finished"]
    assert int(torch.load(tmp_path / "b" / CKPT, weights_only=True)["step"]) == doc["step"]
    assert train(ds, tmp_path / "b", cfg, progress=False)["finished"]
    b = torch.load(tmp_path / "b" / CKPT, weights_only=True)
    for part in ("model", "ema"):
        for k, v in a[part].items():
            assert torch.equal(v, b[part][k]), (part, k)


def test_train_fraction_is_a_nested_hash_subset_of_the_objects(tmp_path):
    """``in_fraction`` against SHA-256 computed here; nested; about the asked share; load_data
    keeps exactly those objects' samples."""
    import hashlib

    from tmd_torque.network.train import in_fraction, load_data

    ids = [f"proc-{k:05d}" for k in range(3000)]
    for f in (0.25, 0.5):
        want = {i for i in ids if int(hashlib.sha256(i.encode()).hexdigest()[:16], 16)
                < f * 2 ** 64}
        got = {i for i in ids if in_fraction(i, f)}
        assert got == want and abs(len(got) / len(ids) - f) < 0.03
    assert {i for i in ids if in_fraction(i, 0.25)} <= {i for i in ids if in_fraction(i, 0.5)}
    ds = tmp_path / "ds"
    _write_tiny_dataset(ds)
    full = load_data(ds, ("train",))
    half = load_data(ds, ("train",), object_fraction=0.5)
    keep = {o for o in set(full.object_id) if in_fraction(o, 0.5)}
    assert set(half.object_id) == keep and half.n == int(np.isin(full.object_id, list(keep)).sum())
    with pytest.raises(ValueError):
        load_data(ds, ("train",), object_fraction=0.0)
    with pytest.raises(ValueError):
        TrainConfig(train_fraction=1.5)
