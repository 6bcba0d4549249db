"""Shipped weights: a safetensors file + a JSON card, checked before use.

``<name>.safetensors`` holds the state dict (tensors only, no pickled code); ``<name>.json``
holds the architecture (``NetConfig``), the input normalisation (also inside the state dict as
buffers), the dataset it was trained on (manifest hash, card), the training metrics and the
SHA-256 of the safetensors file. ``load_weights`` refuses a missing, truncated, corrupt or
mismatched file with a ``WeightsError`` naming the file.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

from tmd_torque.atomic import atomic_write, atomic_write_text
from tmd_torque.network.model import NetConfig, TorqueNet

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
DEFAULT_NAME = "torque_net"
CARD_FORMAT = "tmd_torque/torque-net-weights"


class WeightsError(ValueError):
    """The weights (or their card) cannot be used; the message names the file."""


def weights_paths(path=None) -> tuple[Path, Path]:
    """(safetensors, card) of a weights base path (default: the shipped ``torque_net``)."""
    base = Path(path) if path is not None else WEIGHTS_DIR / DEFAULT_NAME
    if base.suffix in (".safetensors", ".json"):
        base = base.with_suffix("")
    return base.with_suffix(".safetensors"), base.with_suffix(".json")


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_weights(model: TorqueNet, path, card: dict, dtype=None) -> tuple[Path, Path]:
    """Write the state dict (safetensors) and the card (with the file's SHA-256), atomically.

    ``dtype`` (e.g. ``torch.float16``) stores the floating-point tensors in that type (the
    shipped weights: half the size); ``load_weights`` always builds the float32 model."""
    from safetensors.torch import save_file

    st_path, card_path = weights_paths(path)
    st_path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    if dtype is not None:
        state = {k: v.to(dtype) if v.is_floating_point() else v for k, v in state.items()}
    atomic_write(st_path, lambda tmp: save_file(state, tmp), suffix=".safetensors")
    doc = {"format": CARD_FORMAT, "version": 1, **card, "config": model.cfg.to_dict(),
           "x_mean": model.head.x_mean.tolist(), "x_std": model.head.x_std.tolist(),
           "weights_file": st_path.name, "stored_dtype": str(dtype or "float32"),
           "sha256": sha256_file(st_path)}
    atomic_write_text(card_path, json.dumps(doc, indent=1))
    return st_path, card_path


def load_card(path=None) -> dict:
    _, card_path = weights_paths(path)
    if not card_path.is_file():
        raise WeightsError(f"{card_path}: weights card not found")
    try:
        doc = json.loads(card_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise WeightsError(f"{card_path}: corrupt weights card ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != CARD_FORMAT:
        raise WeightsError(f"{card_path}: not a {CARD_FORMAT} card")
    for k in ("config", "sha256", "x_mean", "x_std"):
        if k not in doc:
            raise WeightsError(f"{card_path}: card misses {k!r}")
    return doc


def load_weights(path=None) -> tuple[TorqueNet, dict]:
    """(model in eval mode, card) after checking the file's SHA-256 against the card."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    st_path, card_path = weights_paths(path)
    card = load_card(path)
    if not st_path.is_file():
        raise WeightsError(f"{st_path}: weights file not found")
    digest = sha256_file(st_path)
    if digest != card["sha256"]:
        raise WeightsError(f"{st_path}: SHA-256 {digest[:12]}... does not match its card "
                           f"{card_path.name} ({str(card['sha256'])[:12]}...): truncated, "
                           "corrupt or not the trained file")
    try:
        cfg = NetConfig.from_dict(card["config"])
        state = {k: v.float() if v.is_floating_point() else v
                 for k, v in load_file(str(st_path)).items()}
        model = TorqueNet(cfg)
        model.load_state_dict(state, strict=True)
    except (SafetensorError, RuntimeError, TypeError, ValueError) as exc:
        raise WeightsError(f"{st_path}: cannot load the weights ({exc})") from exc
    for name, t in model.state_dict().items():
        if not torch.isfinite(t).all():
            raise WeightsError(f"{st_path}: tensor {name} holds NaN/inf")
    model.eval()
    return model, card
