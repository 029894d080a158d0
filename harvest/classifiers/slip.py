"""The slip classifier (SPEC §5): the paper's LSTM (Hochreiter & Schmidhuber 1997, "Long Short-Term
Memory", Neural Computation) over the last 5 frames' features, and its per-frame adapter for the
runtime.

Network (152,003 parameters)::

    (B, 5, 7) → LSTM(7, 64, num_layers=5, dropout=0.2, batch_first) → last time step (B, 64)
              → Dropout(0.3) → Linear(64, 3) → logits (B, 3)

``forward`` returns logits (what the cross-entropy loss sees); softmax is applied only where
probabilities are wanted (:func:`probabilities`, :class:`SlipPredictor`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from harvest.engine.registry import register_model

NUM_FEATURES = 7
NUM_CLASSES = 3
WINDOW = 5


class SlipLSTM(nn.Module):
    """LSTM slip classifier.

    Args:
        num_features: features per frame (7: three area shares and the strawberry box w, h, x, y).
        hidden: LSTM hidden size (paper: 64).
        num_layers: stacked LSTM layers (paper: 5).
        lstm_dropout: dropout between LSTM layers (paper: 0.2).
        dropout: dropout on the last step's hidden state before the classifier (paper: 0.3).
        num_classes: 3 (normal, slipping, slipped).
    """

    def __init__(self, num_features: int = NUM_FEATURES, hidden: int = 64, num_layers: int = 5,
                 lstm_dropout: float = 0.2, dropout: float = 0.3, num_classes: int = NUM_CLASSES):
        super().__init__()
        self.lstm = nn.LSTM(num_features, hidden, num_layers=num_layers, dropout=lstm_dropout, batch_first=True)
        self.dropout = nn.Dropout(dropout)
        self.head = nn.Linear(hidden, num_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, num_features) standardised features → (B, num_classes) logits."""
        out, _ = self.lstm(x)
        return self.head(self.dropout(out[:, -1]))


@register_model("slip_lstm")
def slip_lstm(num_features: int = NUM_FEATURES, num_classes: int = NUM_CLASSES, hidden: int = 64,
              num_layers: int = 5, lstm_dropout: float = 0.2, dropout: float = 0.3) -> SlipLSTM:
    """The paper's slip LSTM (defaults reproduce it exactly: 152,003 parameters)."""
    return SlipLSTM(num_features, hidden, num_layers, lstm_dropout, dropout, num_classes)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def standardise(features: np.ndarray | torch.Tensor, mean, std):
    """(…, 7) raw features → standardised with the training split's (7,) mean and std."""
    if isinstance(features, torch.Tensor):
        return (features - torch.as_tensor(mean, dtype=features.dtype)) / torch.as_tensor(std, dtype=features.dtype)
    return ((np.asarray(features, np.float32) - mean) / std).astype(np.float32)


@torch.inference_mode()
def probabilities(model: nn.Module, windows: np.ndarray, mean: np.ndarray, std: np.ndarray,
                  batch: int = 1024, device: torch.device | str = "cpu") -> np.ndarray:
    """(N, 5, 7) raw windows → (N, 3) class probabilities (model put in eval mode)."""
    model.eval()
    out = []
    for start in range(0, len(windows), batch):
        x = torch.from_numpy(standardise(windows[start:start + batch], mean, std)).to(device)
        out.append(torch.softmax(model(x), dim=-1).cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, NUM_CLASSES), np.float32)


class SlipPredictor:
    """Per-frame slip probabilities for the runtime: push a frame's 7 features, get 3 probabilities.

    Keeps the last ``window`` standardised frames in a preallocated buffer of ``2 * window`` rows;
    each frame is written twice (row ``i`` and row ``i + window``), so the most recent ``window``
    frames are always one contiguous slice and nothing is copied or allocated for the window per
    frame. The model may be an eager module or a TorchScript module with the same signature.

    Args:
        model: maps (1, window, 7) float32 → (1, 3) logits.
        mean, std: (7,) standardisation stored in the checkpoint.
        window: frames per window (5).
    """

    def __init__(self, model, mean, std, window: int = WINDOW):
        self.model = model.eval() if hasattr(model, "eval") else model
        self.window = window
        self._mean = np.asarray(mean, np.float32).reshape(-1)
        self._inv_std = (1.0 / np.asarray(std, np.float32)).reshape(-1)
        self._buffer = np.zeros((2 * window, self._mean.shape[0]), np.float32)
        self._tensor = torch.from_numpy(self._buffer)  # shares memory with the buffer
        self._views = [self._tensor[i:i + window].unsqueeze(0) for i in range(window)]
        self._probs = np.zeros(NUM_CLASSES, np.float32)
        self._pos = 0
        self._seen = 0

    @classmethod
    def from_checkpoint(cls, path) -> "SlipPredictor":
        """Build from a ``train slip`` checkpoint (weights_only load; standardisation from ``extra``)."""
        from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint

        ckpt = load_checkpoint(path, expect={"task": "slip"})
        extra = ckpt.get("extra") or {}
        return cls(build_from_checkpoint(ckpt, path), extra["mean"], extra["std"], int(extra.get("window", WINDOW)))

    def reset(self) -> None:
        """Forget the frames of the previous episode."""
        self._pos = 0
        self._seen = 0

    @property
    def ready(self) -> bool:
        """True once ``window`` frames have been pushed since the last reset."""
        return self._seen >= self.window

    def push(self, features) -> np.ndarray | None:
        """Add one frame's (7,) raw features; return (3,) probabilities, or None before ``window`` frames.

        The returned array is reused by the next call; copy it to keep it.
        """
        row = self._pos
        np.subtract(features, self._mean, out=self._buffer[row])
        np.multiply(self._buffer[row], self._inv_std, out=self._buffer[row])
        self._buffer[row + self.window] = self._buffer[row]
        self._pos = (row + 1) % self.window
        self._seen += 1
        if self._seen < self.window:
            return None
        with torch.inference_mode():
            # after writing row r the oldest frame sits at row r + 1 (mod window)
            logits = self.model(self._views[self._pos])
            self._probs[:] = torch.softmax(logits[0], dim=-1).numpy()
        return self._probs


def slip_info():
    """Parameter counts and FLOPs of the slip LSTM per layer, as a Table (``harvest info slip``).

    GFLOPs count one 5-frame window: an LSTM layer does ``4·hidden·(in + hidden)`` multiply-adds
    per time step (four gates), a multiply-add is 2 FLOPs; element-wise gate maths is ignored.
    """
    from harvest.engine.tables import Table

    model = slip_lstm()
    lstm = model.lstm
    rows, macs = [], 0
    for layer in range(lstm.num_layers):
        params = sum(p.numel() for name, p in lstm.named_parameters() if name.endswith(f"_l{layer}"))
        inputs = lstm.input_size if layer == 0 else lstm.hidden_size
        layer_macs = WINDOW * 4 * lstm.hidden_size * (inputs + lstm.hidden_size)
        macs += layer_macs
        rows.append([f"lstm.l{layer}", f"LSTM({inputs}, {lstm.hidden_size})", params, 2 * layer_macs])
    rows.append(["dropout", f"Dropout({model.dropout.p})", 0, 0])
    head_macs = model.head.in_features * model.head.out_features
    macs += head_macs
    rows.append(["head", f"Linear({model.head.in_features}, {model.head.out_features})",
                 count_parameters(model.head), 2 * head_macs])
    total = count_parameters(model)
    rows.append(["total", "slip_lstm", total, 2 * macs])
    return Table("slip_lstm (SPEC §5): 7 features x 5 frames -> 3 classes", ["layer", "module", "params", "FLOPs"],
                 rows, notes=[f"{total:,} parameters (paper's network: 152,003)", "FLOPs per 5-frame window"],
                 data={"model": "slip_lstm", "params": total, "gflops": 2 * macs / 1e9, "window": WINDOW,
                       "layers": [dict(zip(("layer", "module", "params", "flops"), r)) for r in rows]})
