"""Training SPANet-soft on a dataset directory.

SmoothL1 between predicted and empirical success-rate vectors (paper, "SPANet-soft"), a
train/validation split drawn from the seed, SPANet's photometric augmentation, and the
weights of the epoch with the lowest validation loss kept (with no validation split: the
last epoch's).

Optimizer. SPANet used SGD (lr 1e-3, momentum 0.9, weight decay 1e-4) for 400 epochs on
2,450 trials. The default here is Adam (lr 1e-3, same weight decay): a user's dataset grows a
few trials at a time and training runs on a CPU, where 400 epochs do not fit; Adam reaches the
same loss in a tenth of the epochs on our synthetic checks. ``optimizer="sgd"`` restores
SPANet's recipe.
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from .augment import AugmentConfig, augment
from .crop import load_crop
from .dataset import SpanetDataset
from .encoding import encode_bite_size, encode_environment
from .errors import SpanetInputError
from .network import SpanetSoft

__all__ = ["EpochStats", "TrainConfig", "TrainResult", "split_indices", "train_spanet"]


@dataclass(frozen=True)
class TrainConfig:
    """Training settings.

    Attributes:
        epochs: passes over the training split, >= 1.
        batch_size: crops per step, >= 1 (SPANet: 33).
        val_fraction: share of records held out for validation, in [0, 1).
        seed: seeds the split, the initial weights, the batch order and the augmentation.
        lr: learning rate, > 0.
        weight_decay: L2 weight decay, >= 0 (SPANet: 1e-4).
        optimizer: "adam" (default, see module docstring) or "sgd" (SPANet: momentum 0.9).
        augment: apply :func:`augment` to training batches.
        smooth_l1_beta: SmoothL1's transition point (torch default 1.0, as SPANet).
    """

    epochs: int = 60
    batch_size: int = 16
    val_fraction: float = 0.2
    seed: int = 0
    lr: float = 1e-3
    weight_decay: float = 1e-4
    optimizer: str = "adam"
    augment: bool = True
    smooth_l1_beta: float = 1.0
    augmentation: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.epochs, int) or self.epochs < 1:
            raise SpanetInputError(f"epochs = {self.epochs!r} must be an integer >= 1")
        if not isinstance(self.batch_size, int) or self.batch_size < 1:
            raise SpanetInputError(f"batch_size = {self.batch_size!r} must be an integer >= 1")
        if not (isinstance(self.val_fraction, (int, float)) and 0.0 <= self.val_fraction < 1.0):
            raise SpanetInputError(f"val_fraction = {self.val_fraction!r} must be in [0, 1)")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise SpanetInputError(f"lr = {self.lr!r} must be > 0")
        if not (math.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise SpanetInputError(f"weight_decay = {self.weight_decay!r} must be >= 0")
        if self.optimizer not in ("adam", "sgd"):
            raise SpanetInputError(f"optimizer = {self.optimizer!r}; allowed: adam, sgd")
        if not self.smooth_l1_beta > 0:
            raise SpanetInputError(f"smooth_l1_beta = {self.smooth_l1_beta!r} must be > 0")


@dataclass(frozen=True)
class EpochStats:
    """Losses of one epoch: mean SmoothL1 (train: augmented batches), validation MAE per action."""

    epoch: int
    train_loss: float
    val_loss: float | None
    val_mae: tuple[float, float, float] | None


@dataclass(frozen=True, eq=False)
class TrainResult:
    """A trained network (eval mode, best epoch's weights) and how it got there."""

    model: SpanetSoft
    history: tuple[EpochStats, ...]
    best_epoch: int
    train_indices: tuple[int, ...]
    val_indices: tuple[int, ...]
    data_hash: str
    config: TrainConfig

    def metadata(self) -> dict:
        """JSON-like training metadata for :func:`save_checkpoint`'s ``extra``."""
        return {
            "train_config": asdict(self.config),
            "n_train": len(self.train_indices),
            "n_val": len(self.val_indices),
            "best_epoch": self.best_epoch,
            "history": [asdict(h) for h in self.history],
        }


def split_indices(n: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random train/validation split of ``n`` records: (train indices, val indices), sorted.

    With ``val_fraction`` > 0 and n >= 2 the validation split has at least one record and the
    training split keeps at least one.
    """
    perm = np.random.default_rng(seed).permutation(n)
    n_val = int(round(n * val_fraction))
    if val_fraction > 0 and n >= 2:
        n_val = min(max(n_val, 1), n - 1)
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


class _Tensors:
    """Side inputs and targets of a dataset as tensors; crops are read per batch from disk."""

    def __init__(self, data: SpanetDataset) -> None:
        self.paths = [r.image for r in data.records]
        self.env = torch.from_numpy(np.stack([encode_environment(r.environment) for r in data.records]))
        self.size = torch.from_numpy(np.stack([encode_bite_size(r.bite_sized) for r in data.records]))
        self.y = torch.from_numpy(np.asarray(data.targets, dtype=np.float32))

    def batch(self, idx: np.ndarray) -> tuple[torch.Tensor, ...]:
        crops = torch.from_numpy(np.stack([load_crop(self.paths[i]) for i in idx]))
        t = torch.as_tensor(idx)
        return crops, self.env[t], self.size[t], self.y[t]


def _evaluate(model: SpanetSoft, data: _Tensors, idx: np.ndarray, batch_size: int, beta: float) -> tuple[float, np.ndarray]:
    model.eval()
    loss_sum, err_sum = 0.0, np.zeros(3)
    with torch.no_grad():
        for s in range(0, len(idx), batch_size):
            crops, env, size, y = data.batch(idx[s : s + batch_size])
            pred = model(crops, env, size)
            loss_sum += float(F.smooth_l1_loss(pred, y, beta=beta, reduction="sum")) / 3.0
            err_sum += (pred - y).abs().sum(0).numpy()
    return loss_sum / len(idx), err_sum / len(idx)


def train_spanet(data: SpanetDataset, config: TrainConfig = TrainConfig(), progress: bool = True) -> TrainResult:
    """Train a fresh :class:`SpanetSoft` on ``data``.

    Args:
        data: from :func:`read_dataset`.
        config: settings (seeded: the same data, config and torch version give the same weights).
        progress: show tqdm progress bars (epochs, and batches within an epoch) on stderr.

    Returns:
        :class:`TrainResult` with the model of the best validation epoch, in eval mode.
    """
    n = len(data)
    if n < 1:
        raise SpanetInputError("the dataset has no records")
    train_idx, val_idx = split_indices(n, config.val_fraction, config.seed)
    tensors = _Tensors(data)
    with torch.random.fork_rng(devices=[]):  # seeded init without touching the caller's RNG
        torch.manual_seed(config.seed)
        model = SpanetSoft()
    opt: torch.optim.Optimizer
    if config.optimizer == "adam":
        opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    else:
        opt = torch.optim.SGD(model.parameters(), lr=config.lr, momentum=0.9, weight_decay=config.weight_decay)
    gen = torch.Generator().manual_seed(config.seed)

    history: list[EpochStats] = []
    best_loss, best_epoch, best_state = math.inf, config.epochs, None
    epochs = tqdm(range(1, config.epochs + 1), desc="train-spanet", unit="epoch", disable=not progress)
    for epoch in epochs:
        model.train()
        order = train_idx[torch.randperm(len(train_idx), generator=gen).numpy()]
        total = 0.0
        steps = range(0, len(order), config.batch_size)
        for s in tqdm(steps, desc=f"epoch {epoch}", unit="batch", leave=False, disable=not progress):
            crops, env, size, y = tensors.batch(order[s : s + config.batch_size])
            if config.augment:
                crops = augment(crops, gen, config.augmentation)
            loss = F.smooth_l1_loss(model(crops, env, size), y, beta=config.smooth_l1_beta)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(y)
        train_loss = total / len(order)
        if len(val_idx):
            val_loss, mae = _evaluate(model, tensors, val_idx, config.batch_size, config.smooth_l1_beta)
            m0, m1, m2 = (float(m) for m in mae)  # one per action
            history.append(EpochStats(epoch, train_loss, val_loss, (m0, m1, m2)))
            if val_loss < best_loss:
                best_loss, best_epoch, best_state = val_loss, epoch, copy.deepcopy(model.state_dict())
            epochs.set_postfix(train=f"{train_loss:.4f}", val=f"{val_loss:.4f}", best=best_epoch)
        else:
            history.append(EpochStats(epoch, train_loss, None, None))
            epochs.set_postfix(train=f"{train_loss:.4f}")
    if best_state is not None:
        model.load_state_dict(best_state)
    model.eval()
    return TrainResult(
        model=model,
        history=tuple(history),
        best_epoch=best_epoch,
        train_indices=tuple(int(i) for i in train_idx),
        val_indices=tuple(int(i) for i in val_idx),
        data_hash=data.data_hash,
        config=config,
    )
