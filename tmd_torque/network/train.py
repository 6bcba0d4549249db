"""Training of the torque network (paper Sec. IV-B) on a ``tmd_torque.data`` dataset.

Data. One sample = (o, h, q, F_g, tau) with o the exact or the observed SDF of its grasp
(``tmd_torque.data.observations``), drawn with probability ``observed_fraction`` for the observed
kind where the grasp has one. Labels: by default only optimizer solutions ('optimal') whose
torques HELD the object at F_g in the simulation (``held_only``; the paper trains on all
optimizer labels; here the simulator's verdict removes labels whose minimal torques sit on the
wrong side of the friction edge in the simulator that judges them). Train/val are the dataset's
object splits (the test split is never loaded here).

Loss (``loss``): ``tau``, L2 on tau (N m), the paper's; ``unit``, L2 on the unit-load torque
tau / F_g that the head predicts (Eq. 7 as written in ``model``); ``linear`` between the two:
``mean(||tau_hat - tau||^2 / F_g^p) * mean_train(F_g^p)`` with p = 0, 2, 1 (the constant keeps
the loss's scale comparable). Why offer them: 98 % of the labels are the unit-load solution
scaled by F_g (``labels``, source ``scaled_unit``), so the four labels of a grasp share one
target tau / F_g, and L2 on tau weights a grasp by the F_g^2 its labels drew (F_g ~ U(0.1,
min(20, F_g^max))): the strong grasps (high F_g^max) dominate, and a weak grasp, which only
draws small loads, weighs 1/400 at 0.5 N of a strong one at 10 N. ``unit`` weights every label
alike in the quantity the network predicts; ``linear`` keeps some of the emphasis on the loads
where an error of the same relative size moves the object more. Measured on ds_v3 (1496
objects, 4000 steps, docs/EVALUATION.md): the effective sample size of the ``tau`` weights is
28 % of the held training labels (``linear`` 57 %), yet ``tau`` is the best of the three on the
validation labels (MAE 0.113 N m; ``linear`` 0.124, and worse in relative error too: median
0.44 vs 0.39; ``unit`` 0.18-0.20 and unstable, stopped at step 1250): the unit-load torque
max|tau| / F_g spans two orders of magnitude (q50 0.18, q99 3.9, max 17 N m per N: weak grasps
need many N m per newton), and the weighted losses are dominated by those few grasps. So
``tau`` stays the default. Optimiser: Adam. Schedule (documented choice): the paper's
lr 1e-4 over 100k iterations does not fit this CPU's budget (~8k steps of batch 64 in ~30 min for
the ``cpu`` net), so lr 1e-3 with a 200-step warm-up and cosine decay to 1e-5 over ``steps``;
the weights of the best validation MAE are kept. Regularisers (off by default): ``dropout`` in
the head (``NetConfig.dropout``, identity at inference, so every runtime is unchanged) and
``ema``, an exponential moving average of the weights (``torch.optim.swa_utils.AveragedModel``,
updated after every step, in the checkpoint); with it the average is what is validated and
kept. Subnormal floats are flushed to zero (``torch.set_flush_denormal``): weights decaying
towards 0 are the likely (not verified) cause of the 10x slower steps of a weight-decay run.

Contact features: for a net with ``contact_dim`` > 0 (``cpu-contact``) phi(o, q) of every exact
and observed grid is computed once before the first step (``attach_contact_features``, ~40 s for
ds_v3's 15 500 training and validation grasps) and drawn with the grid of the same kind.

Reliability: a checkpoint (model, optimiser, step, RNG states, config, normalisation, dataset
hash, history) is written atomically every ``checkpoint_every_s`` seconds and at every
validation; the same command resumes from it after a crash (``kill -9``), bit-identically
continuing the sample stream. Progress: a tqdm bar with loss and ETA; ``metrics.json`` and
``training_curve.png`` in the run folder.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from tmd_torque.atomic import atomic_write, atomic_write_text
from tmd_torque.network.model import CONFIGS, N_X, TorqueNet, make_x, pose_features

log = logging.getLogger(__name__)

CKPT = "checkpoint.pt"
#: training losses and the exponent p of their weight 1 / F_g^p (module docstring)
LOSS_EXPONENTS = {"tau": 0, "linear": 1, "unit": 2}
LOSSES = tuple(LOSS_EXPONENTS)


@dataclass(frozen=True)
class TrainConfig:
    net: str = "cpu"
    steps: int = 8000
    batch: int = 64
    lr: float = 1e-3
    lr_min: float = 1e-5
    warmup_steps: int = 200
    weight_decay: float = 0.0
    loss: str = "tau"
    observed_fraction: float = 0.5
    held_only: bool = True
    seed: int = 0
    eval_every: int = 500
    checkpoint_every_s: float = 60.0
    threads: int = 2
    #: dropout in the head (``NetConfig.dropout``; 0: the net's own)
    dropout: float = 0.0
    #: share of the training objects trained on (``in_fraction``; validation always whole)
    train_fraction: float = 1.0
    #: decay of an exponential moving average of the weights (0: none); with it the averaged
    #: weights are the ones validated and kept
    ema: float = 0.0

    def __post_init__(self):
        if self.net not in CONFIGS:
            raise ValueError(f"net must be one of {sorted(CONFIGS)}, got {self.net!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if self.steps < 1 or self.batch < 1 or self.eval_every < 1 or self.threads < 1:
            raise ValueError("steps, batch, eval_every and threads must be >= 1")
        if not (0 < self.lr_min <= self.lr) or not 0 <= self.observed_fraction <= 1 \
                or not 0 <= self.weight_decay < 1 or not 0 <= self.dropout < 1 \
                or not 0 <= self.ema < 1 or not 0 < self.train_fraction <= 1:
            raise ValueError("need 0 < lr_min <= lr, observed_fraction in [0, 1] and "
                             "weight_decay, dropout and ema in [0, 1), train_fraction in (0, 1]")

    def net_config(self):
        """The architecture trained: ``CONFIGS[net]`` with this run's dropout, if any."""
        from dataclasses import replace

        base = CONFIGS[self.net]
        return replace(base, dropout=self.dropout) if self.dropout > 0 else base

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class TrainData:
    """Grids per grasp (uint8 codes) and labels per sample of some splits of a dataset."""

    sdf_exact: np.ndarray       # (G, 48, 48, 48) uint8
    sdf_observed: np.ndarray    # (G, 48, 48, 48) uint8
    has_observed: np.ndarray    # (G,) bool
    grasp: np.ndarray           # (L,) index into the grids
    x_raw: np.ndarray           # (L, 19) float32 [pose features, q, F_g]
    tau_nm: np.ndarray          # (L, 12)
    object_id: np.ndarray       # (L,)
    family: np.ndarray          # (L,)
    held: np.ndarray            # (L,) bool (sim verdict of the label)
    dataset_hash: str
    #: contact features phi per grid (G, N_CONTACT) float16, set by ``attach_contact_features``
    phi_exact: np.ndarray | None = None
    phi_observed: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.grasp)


def grasp_q(data: TrainData) -> np.ndarray:
    """(G, 12) joint angles of each grid's grasp (all labels of a grasp share them)."""
    q = np.full((len(data.sdf_exact), 12), np.nan)
    q[data.grasp] = data.x_raw[:, 6:18]
    if not np.all(np.isfinite(q)):
        raise ValueError("a grid has no label (no joint angles)")
    return q


def attach_contact_features(data: TrainData, *, progress: bool = True) -> TrainData:
    """Compute phi (``contact_features``) of every exact and observed grid of ``data``; the
    observed ones only where the grasp has an observation (elsewhere the exact grid is used,
    as in ``batch_grids``)."""
    from tmd_torque.network.contact_features import features_for_grids

    q = grasp_q(data)
    t0 = time.perf_counter()
    data.phi_exact = features_for_grids(data.sdf_exact, q, progress=progress)
    data.phi_observed = data.phi_exact.copy()
    has = np.flatnonzero(data.has_observed)
    if len(has):
        data.phi_observed[has] = features_for_grids(data.sdf_observed[has], q[has],
                                                    progress=progress)
    log.info("contact features of %d grids in %.0f s", len(q), time.perf_counter() - t0)
    return data


def dataset_hash(records: list[tuple[str, str]]) -> str:
    """SHA-256 over the sorted (object id, shard sha256) pairs a model was trained on."""
    h = hashlib.sha256()
    for oid, sha in sorted(records):
        h.update(f"{oid}:{sha}\n".encode())
    return h.hexdigest()


def in_fraction(object_id: str, fraction: float) -> bool:
    """Whether an object is in the deterministic ``fraction`` subset of objects: the first 8
    bytes of SHA-256(id) as a number in [0, 1) below ``fraction`` (nested: a smaller
    fraction's objects are in every larger one; independent of family and of id order)."""
    h = int.from_bytes(hashlib.sha256(object_id.encode()).digest()[:8], "big")
    return h / 2.0 ** 64 < fraction


def load_data(ds_dir, splits, *, held_only: bool = True, require_observed: bool = False,
              max_objects: int | None = None, object_fraction: float = 1.0) -> TrainData:
    """The samples of ``splits`` (module docstring); grasps without kept labels are dropped.

    ``ds_dir`` is one dataset folder or a sequence of them (e.g. the committed ``data/ds_v1``
    and a newer ``data/ds_v2``): their samples are concatenated (grid indices offset), and the
    dataset hash is then the SHA-256 over the folders' names and their own hashes, in the order
    given; a folder with no usable sample of ``splits`` is skipped with a warning, none at all
    is an error. The split of an object is a function of its id (``tmd_torque.data.split``), so
    it is the same object in the same split in every folder. ``object_fraction`` < 1 keeps
    only the objects ``in_fraction`` (learning curves on a share of the objects)."""
    if not 0.0 < object_fraction <= 1.0:
        raise ValueError(f"object_fraction must be in (0, 1], got {object_fraction}")
    if isinstance(ds_dir, (list, tuple)):
        if not ds_dir:
            raise ValueError("no dataset folder given")
        if len(ds_dir) == 1:
            return load_data(ds_dir[0], splits, held_only=held_only,
                             require_observed=require_observed, max_objects=max_objects,
                             object_fraction=object_fraction)
        parts, h = [], hashlib.sha256()
        for d in ds_dir:
            try:
                part = load_data(d, splits, held_only=held_only,
                                 require_observed=require_observed, max_objects=max_objects,
                                 object_fraction=object_fraction)
            except ValueError as e:
                if "no usable samples" not in str(e):
                    raise
                log.warning("%s", e)
                continue
            parts.append(part)
            h.update(f"{Path(d).name}:{part.dataset_hash}\n".encode())
        if not parts:
            raise ValueError(f"{[str(d) for d in ds_dir]}: no usable samples in splits "
                             f"{list(splits)}")
        offsets = np.cumsum([0] + [len(p.sdf_exact) for p in parts[:-1]])
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
        return TrainData(cat("sdf_exact"), cat("sdf_observed"), cat("has_observed"),
                         np.concatenate([p.grasp + o for p, o in zip(parts, offsets,
                                                                     strict=True)]),
                         cat("x_raw"), cat("tau_nm"), cat("object_id"), cat("family"),
                         cat("held"), h.hexdigest())
    from tmd_torque.data.generate import load_shard, read_manifest
    from tmd_torque.data.observations import load_observations

    ds = Path(ds_dir)
    doc = read_manifest(ds)
    if doc is None:
        raise FileNotFoundError(f"{ds}: no dataset manifest")
    ex, ob, has, gi, xs, taus, oids, fams, helds, recs = [], [], [], [], [], [], [], [], [], []
    n_g = 0
    for oid, rec in sorted(doc["objects"].items()):
        if rec["status"] != "done" or rec["split"] not in splits:
            continue
        if object_fraction < 1.0 and not in_fraction(oid, object_fraction):
            continue
        if max_objects is not None and len(recs) >= max_objects:
            break
        sdf_path = ds / "sdf" / f"{oid}.npz"
        if not sdf_path.is_file():
            continue  # observations not built yet for this object
        a = load_shard(ds / rec["shard"])
        keep = a["status"] == "optimal"
        if held_only:
            keep &= a["held"]
        if not keep.any():
            continue
        o = load_observations(sdf_path)
        if len(o["exact"]) != len(a["q_closed_rad"]):
            raise ValueError(f"{sdf_path}: {len(o['exact'])} grids for "
                             f"{len(a['q_closed_rad'])} grasps; rebuild the observations")
        if require_observed and not bool(o["has_observed"]):
            continue
        recs.append((oid, rec["sha256"]))
        used = np.unique(a["label_grasp"][keep])
        remap = {int(g): n_g + k for k, g in enumerate(used)}
        ex.append(o["exact"][used])
        ob.append(o["observed"][used])
        has.append(np.full(len(used), bool(o["has_observed"])))
        n_g += len(used)
        lg = a["label_grasp"][keep]
        gi.append(np.array([remap[int(g)] for g in lg], dtype=np.int64))
        pf = pose_features(a["p_hand_object_m"][lg], a["quat_xyzw_object_hand"][lg])
        xs.append(make_x(pf, a["q_closed_rad"][lg], a["f_g_n"][keep]))
        taus.append(a["tau_nm"][keep].astype(np.float32))
        oids.append(np.full(int(keep.sum()), oid))
        fams.append(np.full(int(keep.sum()), rec["family"]))
        helds.append(a["held"][keep])
    if not recs:
        raise ValueError(f"{ds}: no usable samples in splits {list(splits)} (are the SDF "
                         "observations built? `tmd-torque data observations DIR`)")
    return TrainData(np.concatenate(ex), np.concatenate(ob), np.concatenate(has),
                     np.concatenate(gi), np.concatenate(xs), np.concatenate(taus),
                     np.concatenate(oids), np.concatenate(fams), np.concatenate(helds),
                     dataset_hash(recs))


def dataset_names(ds_dir) -> str:
    """The folder name(s) of ``ds_dir`` (one path or a sequence), joined with '+'."""
    dirs = ds_dir if isinstance(ds_dir, (list, tuple)) else [ds_dir]
    return "+".join(Path(d).name for d in dirs)


def grids_to_tensor(codes: np.ndarray) -> torch.Tensor:
    """(B, 48, 48, 48) uint8 codes -> (B, 1, 48, 48, 48) float32 d / truncation in [-1, 1]."""
    t = torch.from_numpy(np.ascontiguousarray(codes)).to(torch.float32)
    return (t / 127.5 - 1.0).unsqueeze(1)


def batch_grids(data: TrainData, idx: np.ndarray, observed: np.ndarray) -> torch.Tensor:
    g = data.grasp[idx]
    codes = np.where(observed[:, None, None, None], data.sdf_observed[g], data.sdf_exact[g])
    return grids_to_tensor(codes)


def batch_phi(data: TrainData, idx: np.ndarray, observed: np.ndarray) -> torch.Tensor | None:
    """(B, N_CONTACT) float32 contact features of samples ``idx`` (None without features)."""
    if data.phi_exact is None:
        return None
    g = data.grasp[idx]
    phi = np.where(observed[:, None], data.phi_observed[g], data.phi_exact[g])
    return torch.from_numpy(phi.astype(np.float32))


def lr_at(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    u = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr_min + 0.5 * (cfg.lr - cfg.lr_min) * (1 + math.cos(math.pi * min(1.0, u)))


@torch.no_grad()
def predict(model: TorqueNet, data: TrainData, observed: bool, batch: int = 256) -> np.ndarray:
    """(L, 12) predictions for every sample of ``data`` on one SDF kind (exact / observed)."""
    model.eval()
    out = np.zeros((data.n, 12), np.float32)
    for s in range(0, data.n, batch):
        idx = np.arange(s, min(data.n, s + batch))
        obs = np.full(len(idx), observed) & data.has_observed[data.grasp[idx]]
        out[idx] = model(batch_grids(data, idx, obs), torch.from_numpy(data.x_raw[idx]),
                         batch_phi(data, idx, obs)).numpy()
    return out


def accuracy(pred: np.ndarray, tau: np.ndarray) -> dict:
    """Per-joint MAE (N m), overall MAE, and the median relative error ||e|| / ||tau||."""
    err = pred - tau
    rel = np.linalg.norm(err, axis=1) / np.maximum(np.linalg.norm(tau, axis=1), 1e-9)
    return {"mae_nm": float(np.abs(err).mean()),
            "mae_per_joint_nm": [float(v) for v in np.abs(err).mean(axis=0)],
            "rel_err_median": float(np.median(rel)), "rel_err_q90": float(np.quantile(rel, 0.9)),
            "n": int(len(tau))}


def make_loss(kind: str, f_g_train):
    """The training loss ``(tau_hat, tau, F_g) -> scalar`` of ``kind`` (module docstring);
    ``f_g_train``: the training samples' F_g (N), for the scale mean_train(F_g^p)."""
    p = LOSS_EXPONENTS.get(kind)
    if p is None:
        raise ValueError(f"loss must be one of {LOSSES}, got {kind!r}")
    if p == 0:
        return lambda pred, tau, f_g: torch.mean((pred - tau) ** 2)
    f = np.asarray(f_g_train, dtype=np.float64)
    if f.size == 0 or not np.all(np.isfinite(f)) or not np.all(f > 0):
        raise ValueError("the weighted losses need positive, finite training loads F_g")
    scale = float(np.mean(f ** p))
    return lambda pred, tau, f_g: torch.mean((pred - tau) ** 2 / f_g[:, None] ** p) * scale


def _save_ckpt(path: Path, payload: dict) -> None:
    atomic_write(path, lambda tmp: torch.save(payload, tmp), suffix=".pt")


def train(ds_dir, out_dir, cfg: TrainConfig, *, progress: bool = True,
          max_wall_s: float | None = None) -> dict:
    """Train (or resume) into ``out_dir``; returns the metrics document (also metrics.json).

    Subnormal floats are flushed to zero while it runs (module docstring) and the process's
    default (not flushed) is restored when it returns: the setting is process-wide, and left on
    it broke other numerical code in the same process (a scipy cKDTree query segfaulted in a
    test that ran after a training)."""
    torch.set_flush_denormal(True)
    try:
        return _train(ds_dir, out_dir, cfg, progress=progress, max_wall_s=max_wall_s)
    finally:
        torch.set_flush_denormal(False)


def _train(ds_dir, out_dir, cfg: TrainConfig, *, progress: bool, max_wall_s: float | None
           ) -> dict:
    from tqdm import tqdm

    from tmd_torque.network.weights import save_weights

    torch.set_num_threads(cfg.threads)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_load = time.perf_counter()
    tr = load_data(ds_dir, ("train",), held_only=cfg.held_only,
                   object_fraction=cfg.train_fraction)
    va = load_data(ds_dir, ("val",), held_only=cfg.held_only)
    log.info("train: %d samples on %d grids, val: %d samples (%.0f s to load)", tr.n,
             len(tr.sdf_exact), va.n, time.perf_counter() - t_load)
    torch.manual_seed(cfg.seed)
    model = TorqueNet(cfg.net_config())
    if model.uses_contacts:
        attach_contact_features(tr, progress=progress)
        attach_contact_features(va, progress=progress)
    mean, std = tr.x_raw.mean(axis=0), tr.x_raw.std(axis=0)
    model.set_normalisation(mean, std)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    ema = None
    if cfg.ema > 0:
        from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

        ema = AveragedModel(model, multi_avg_fn=get_ema_multi_avg_fn(cfg.ema), use_buffers=True)
    loss_fn = make_loss(cfg.loss, tr.x_raw[:, -1])
    rng = np.random.default_rng(cfg.seed)
    step, history, best = 0, [], None
    ckpt_path = out / CKPT
    if ckpt_path.is_file():
        ck = torch.load(ckpt_path, weights_only=True)
        if {**TrainConfig().to_dict(), **ck["config"]} != cfg.to_dict():
            raise ValueError(f"{ckpt_path} was made with another training configuration "
                             f"{ck['config']}; use another --out")
        if ck["dataset_hash"] != tr.dataset_hash:
            raise ValueError(f"{ckpt_path} was trained on another dataset state "
                             f"({ck['dataset_hash'][:12]} vs {tr.dataset_hash[:12]})")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optim"])
        if ema is not None:
            ema.load_state_dict(ck["ema"])
        rng.bit_generator.state = json.loads(ck["np_rng"])
        torch.set_rng_state(ck["torch_rng"])
        step, history, best = int(ck["step"]), json.loads(ck["history"]), json.loads(ck["best"])
        log.info("resuming from %s at step %d", ckpt_path, step)

    def checkpoint():
        _save_ckpt(ckpt_path, {"model": model.state_dict(), "optim": opt.state_dict(),
                               "step": step, "config": cfg.to_dict(),
                               "np_rng": json.dumps(rng.bit_generator.state),
                               "torch_rng": torch.get_rng_state(),
                               "dataset_hash": tr.dataset_hash, "history": json.dumps(history),
                               "best": json.dumps(best),
                               **({"ema": ema.state_dict()} if ema is not None else {})})

    def validate():
        nonlocal best
        m = model if ema is None else ema.module
        ex = accuracy(predict(m, va, False), va.tau_nm)
        ob = accuracy(predict(m, va, True), va.tau_nm)
        score = 0.5 * (ex["mae_nm"] + ob["mae_nm"])
        history.append({"step": step, "train_loss": float(np.mean(losses)) if losses else None,
                        "val_mae_exact_nm": ex["mae_nm"], "val_mae_observed_nm": ob["mae_nm"],
                        "lr": lr_at(cfg, max(0, step - 1)), "wall_s": time.perf_counter() - t0})
        if best is None or score < best["score"]:
            best = {"score": score, "step": step, "val_exact": ex, "val_observed": ob}
            card = {"trained_on": {"dataset": dataset_names(ds_dir),
                                   "dataset_hash": tr.dataset_hash, "n_train_samples": tr.n,
                                   "n_val_samples": va.n, "n_train_grids": len(tr.sdf_exact)},
                    "train_config": cfg.to_dict(), "best_step": step, "val_exact": ex,
                    "val_observed": ob}
            save_weights(m, out / "best", card)
        model.train()

    t0 = time.perf_counter()
    losses: list[float] = []
    t_ck = time.monotonic()
    model.train()
    bar = tqdm(total=cfg.steps, initial=step, desc="train", disable=not progress,
               dynamic_ncols=True)
    try:
        while step < cfg.steps:
            if max_wall_s is not None and time.perf_counter() - t0 > max_wall_s:
                log.info("train: wall-time budget used at step %d (rerun to resume)", step)
                checkpoint()  # the steps since the last checkpoint are kept
                break
            idx = rng.integers(0, tr.n, cfg.batch)
            obs = (rng.random(cfg.batch) < cfg.observed_fraction) & tr.has_observed[tr.grasp[idx]]
            for g in opt.param_groups:
                g["lr"] = lr_at(cfg, step)
            x_raw = torch.from_numpy(tr.x_raw[idx])
            pred = model(batch_grids(tr, idx, obs), x_raw, batch_phi(tr, idx, obs))
            loss = loss_fn(pred, torch.from_numpy(tr.tau_nm[idx]), x_raw[:, -1])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if ema is not None:
                ema.update_parameters(model)
            losses.append(float(loss.detach()))
            losses = losses[-200:]
            step += 1
            bar.update(1)
            if step % 20 == 0:
                bar.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}")
            if step % cfg.eval_every == 0 or step == cfg.steps:
                validate()
                checkpoint()
                t_ck = time.monotonic()
                bar.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}",
                                val_mae=f"{history[-1]['val_mae_exact_nm']:.4f}")
            elif time.monotonic() - t_ck > cfg.checkpoint_every_s:
                checkpoint()
                t_ck = time.monotonic()
    finally:
        bar.close()
    doc = {"config": cfg.to_dict(), "step": step, "finished": step >= cfg.steps,
           "dataset_hash": tr.dataset_hash, "n_train": tr.n, "n_val": va.n, "best": best,
           "history": history}
    atomic_write_text(out / "metrics.json", json.dumps(doc, indent=1))
    if history:
        plot_curve(history, out / "training_curve.png")
    return doc


def plot_curve(history: list[dict], path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    s = [h["step"] for h in history]
    ax.plot(s, [math.sqrt(h["train_loss"]) if h["train_loss"] else np.nan for h in history],
            label="train RMSE (last 200 steps)")
    ax.plot(s, [h["val_mae_exact_nm"] for h in history], label="val MAE, exact SDF")
    ax.plot(s, [h["val_mae_observed_nm"] for h in history], label="val MAE, observed SDF")
    ax.set_xlabel("step")
    ax.set_ylabel("N m")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110), suffix=".png")
    return path


__all__ = ["N_X", "TrainConfig", "TrainData", "accuracy", "load_data", "predict", "train"]
