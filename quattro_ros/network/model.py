"""The decoder-only gain transformer of the Quattro paper.

Sequence layout (length ``L = (T+1) + p + (T-p) = 2T + 1``)::

    positions 0 .. T          state-error tokens x_err_0 .. x_err_T   (state_embed)
    positions T+1 .. T+p      prompt gain tokens of steps T-p .. T-1   (gain_embed, time order)
    positions T+p+1 .. 2T     learnable target tokens for steps T-p-1, T-p-2, .., 0
                              (REVERSE time, mirroring the backward Riccati recursion)

A sinusoidal positional encoding over all ``L`` positions is added, then
``num_layers`` post-norm ``nn.TransformerEncoderLayer`` blocks run under a
causal (upper-triangular) mask, and ``head`` maps the last ``T-p`` positions
back to gain tokens. ``project`` flips them into time order (row 0 = step 0).

The split into ``tokens`` (CPU side: embeddings, target tokens, positions),
``decode`` (the layers with the mask: what the FPGA kernel runs) and
``project`` (head + flip) is part of the contract with the HLS kernel.

A token for one time step is ``[k | K row-major]`` of size ``m * (1 + n)``
(see ``quattro_ros.control.predictor``).
"""
from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

#: Paper configurations (docs/reference.md): 3 layers, d_model 128, 4 heads, dropout 0.1.
PAPER_CONFIGS = {
    "cartpole": dict(n=4, m=1, horizon=30, prompt_len=5, d_model=128, nhead=4, dim_feedforward=256,
                     num_layers=3, dropout=0.1),
    "quadrotor": dict(n=12, m=4, horizon=50, prompt_len=1, d_model=128, nhead=4, dim_feedforward=512,
                      num_layers=3, dropout=0.1),
}

#: Relative floor of a normalizer's std (times the mean std of that group), and an absolute one.
STD_FLOOR_REL = 1e-3
STD_FLOOR_ABS = 1e-8


def sinusoidal_encoding(length: int, d_model: int) -> torch.Tensor:
    """The Vaswani et al. table: pe[pos, 2i] = sin(pos / 10000^(2i/d)), pe[pos, 2i+1] = cos(...)."""
    pos = torch.arange(length, dtype=torch.float64).unsqueeze(1)
    div = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float64) * (-math.log(10000.0) / d_model))
    pe = torch.zeros(length, d_model, dtype=torch.float64)
    pe[:, 0::2] = torch.sin(pos * div)
    pe[:, 1::2] = torch.cos(pos * div)[:, : d_model // 2]
    return pe.float()


def causal_mask(length: int) -> torch.Tensor:
    """Additive float mask [L, L]: 0 on and below the diagonal, -inf above (j > i is hidden from i)."""
    return torch.triu(torch.full((length, length), float("-inf")), diagonal=1)


def _post_norm_layer(layer: nn.TransformerEncoderLayer, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``layer(h, src_mask=mask)`` in eval mode, with the same weights and the same math, in plain
    batched matmuls: at batch 1 on a CPU about 1.2x faster than the layer's own fast path, whose
    masked softmax takes a third of its time."""
    attn = layer.self_attn
    B, L, d = h.shape
    heads = attn.num_heads
    hd = d // heads
    qkv = F.linear(h, attn.in_proj_weight, attn.in_proj_bias).view(B, L, 3, heads, hd).permute(2, 0, 3, 1, 4)
    q, k, v = (t.reshape(B * heads, L, hd) for t in qkv)
    weights = torch.softmax(torch.baddbmm(mask, q, k.transpose(1, 2), alpha=hd ** -0.5), dim=-1)
    a = torch.bmm(weights, v).view(B, heads, L, hd).transpose(1, 2).reshape(B, L, d)
    h = layer.norm1(h + attn.out_proj(a))
    return layer.norm2(h + layer.linear2(F.relu(layer.linear1(h))))


def floored_std(std: torch.Tensor) -> torch.Tensor:
    std = torch.as_tensor(std, dtype=torch.float32)
    floor = max(STD_FLOOR_ABS, STD_FLOOR_REL * float(std.mean())) if std.numel() else STD_FLOOR_ABS
    return torch.clamp(std, min=floor)


class GainTransformer(nn.Module):
    """Predicts the first ``T-p`` gain tokens from the state errors and the last ``p`` exact gains."""

    def __init__(self, n: int, m: int, horizon: int, prompt_len: int, d_model: int = 128, nhead: int = 4,
                 dim_feedforward: int = 256, num_layers: int = 3, dropout: float = 0.1):
        super().__init__()
        if not 1 <= prompt_len < horizon:
            raise ValueError(f"prompt_len must be in [1, horizon-1] = [1, {horizon - 1}], got {prompt_len}")
        if d_model % nhead or d_model % 2:
            raise ValueError(f"d_model ({d_model}) must be even and divisible by nhead ({nhead})")
        self.n, self.m, self.horizon, self.prompt_len = int(n), int(m), int(horizon), int(prompt_len)
        self.d_model, self.nhead, self.dim_feedforward = int(d_model), int(nhead), int(dim_feedforward)
        self.num_layers, self.dropout = int(num_layers), float(dropout)
        self.token_dim = self.m * (1 + self.n)
        self.n_targets = self.horizon - self.prompt_len
        self.seq_len = (self.horizon + 1) + self.prompt_len + self.n_targets  # = 2T + 1

        self.state_embed = nn.Linear(self.n, d_model)
        self.gain_embed = nn.Linear(self.token_dim, d_model)
        self.target_tokens = nn.Parameter(0.02 * torch.randn(self.n_targets, d_model))
        self.layers = nn.ModuleList([
            nn.TransformerEncoderLayer(d_model, nhead, dim_feedforward, dropout, activation="relu",
                                       batch_first=True, norm_first=False)
            for _ in range(num_layers)
        ])
        self.head = nn.Linear(d_model, self.token_dim)

        # Non-trainable state: persistent buffers travel with the weights.
        self.register_buffer("pos_encoding", sinusoidal_encoding(self.seq_len, d_model), persistent=False)
        self.register_buffer("attn_mask", causal_mask(self.seq_len), persistent=False)
        self.register_buffer("x_mean", torch.zeros(self.n))
        self.register_buffer("x_std", torch.ones(self.n))
        self.register_buffer("g_mean", torch.zeros(self.token_dim))
        self.register_buffer("g_std", torch.ones(self.token_dim))
        # Per-feature asinh scales (0: linear). See ``compress``.
        self.register_buffer("x_asinh", torch.zeros(self.n))
        self.register_buffer("g_asinh", torch.zeros(self.token_dim))

    # ------------------------------------------------------------------ config
    def config(self) -> dict:
        """The constructor's arguments (enough to rebuild the module)."""
        return dict(n=self.n, m=self.m, horizon=self.horizon, prompt_len=self.prompt_len, d_model=self.d_model,
                    nhead=self.nhead, dim_feedforward=self.dim_feedforward, num_layers=self.num_layers,
                    dropout=self.dropout)

    @classmethod
    def for_system(cls, system: str, **overrides) -> "GainTransformer":
        if system not in PAPER_CONFIGS:
            raise ValueError(f"no paper config for system '{system}'; known: {', '.join(PAPER_CONFIGS)}")
        return cls(**{**PAPER_CONFIGS[system], **overrides})

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    # ------------------------------------------------------------------ normalizer
    def set_normalizer(self, x_mean, x_std, g_mean, g_std, x_asinh=None, g_asinh=None) -> None:
        """Store the normalizer: asinh scales (0 = linear) and the mean/std after compression.

        State errors [n] and gain tokens [token_dim]; std is floored.
        """
        def put(buf, value, size):
            buf.copy_(torch.as_tensor(value, dtype=torch.float32).expand(size) if np.ndim(value) == 0
                      else torch.as_tensor(value, dtype=torch.float32).reshape(size))

        with torch.no_grad():
            put(self.x_mean, x_mean, self.n)
            self.x_std.copy_(floored_std(torch.as_tensor(x_std, dtype=torch.float32).reshape(self.n)))
            put(self.g_mean, g_mean, self.token_dim)
            self.g_std.copy_(floored_std(torch.as_tensor(g_std, dtype=torch.float32).reshape(self.token_dim)))
            put(self.x_asinh, 0.0 if x_asinh is None else x_asinh, self.n)
            put(self.g_asinh, 0.0 if g_asinh is None else g_asinh, self.token_dim)

    def normalizer(self) -> dict:
        return {k: getattr(self, k).tolist() for k in ("x_mean", "x_std", "g_mean", "g_std", "x_asinh", "g_asinh")}

    @staticmethod
    def compress(values: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """asinh(v / s) where s > 0, v elsewhere.

        Feedforward gains (and state errors) span ten orders of magnitude between
        a cold start and a converged warm start; with s near the typical size,
        asinh keeps relative precision at every scale, where a z-score alone would
        flatten every converged sample to zero.
        """
        safe = torch.where(scale > 0, scale, torch.ones_like(scale))
        return torch.where(scale > 0, torch.asinh(values / safe), values)

    @staticmethod
    def expand(values: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """Inverse of ``compress``."""
        safe = torch.where(scale > 0, scale, torch.ones_like(scale))
        return torch.where(scale > 0, torch.sinh(values) * safe, values)

    def random_inputs(self, generator, batch: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw (x_err [B, T+1, n], prompt [B, p, token_dim]) drawn from the normalizer's
        distribution, for checking an exported or traced model against this one."""
        T, p = self.horizon, self.prompt_len
        xn = self.x_mean + self.x_std * torch.randn(batch, T + 1, self.n, generator=generator)
        gn = self.g_mean + self.g_std * torch.randn(batch, p, self.token_dim, generator=generator)
        return self.expand(xn, self.x_asinh).float(), self.expand(gn, self.g_asinh).float()

    def normalized_gap(self, a: torch.Tensor, b: torch.Tensor) -> float:
        """Largest difference of two raw gain tensors in normalized units."""
        return float((self.normalize_gains(a) - self.normalize_gains(b)).abs().max())

    def normalize_states(self, x_err: torch.Tensor) -> torch.Tensor:
        return (self.compress(x_err, self.x_asinh) - self.x_mean) / self.x_std

    def normalize_gains(self, tokens: torch.Tensor) -> torch.Tensor:
        return (self.compress(tokens, self.g_asinh) - self.g_mean) / self.g_std

    def denormalize_gains(self, tokens_n: torch.Tensor) -> torch.Tensor:
        return self.expand(tokens_n * self.g_std + self.g_mean, self.g_asinh)

    # ------------------------------------------------------------------ the network
    def tokens(self, x_err_n: torch.Tensor, prompt_n: torch.Tensor) -> torch.Tensor:
        """CPU-side part: x_err_n [B, T+1, n], prompt_n [B, p, token_dim] -> h [B, L, d_model]."""
        B = x_err_n.shape[0]
        targets = self.target_tokens.unsqueeze(0).expand(B, -1, -1)
        h = torch.cat([self.state_embed(x_err_n), self.gain_embed(prompt_n), targets], dim=1)
        return h + self.pos_encoding

    def decode(self, h: torch.Tensor) -> torch.Tensor:
        """The layers under the causal mask (the FPGA part): h [B, L, d] -> [B, L, d]."""
        if self.training:   # dropout lives in the nn layers
            for layer in self.layers:
                h = layer(h, src_mask=self.attn_mask, is_causal=True)
            return h
        for layer in self.layers:
            h = _post_norm_layer(layer, h, self.attn_mask)
        return h

    def project(self, h: torch.Tensor) -> torch.Tensor:
        """Head on the target positions, flipped to time order: [B, L, d] -> [B, T-p, token_dim]."""
        return torch.flip(self.head(h[:, -self.n_targets:, :]), dims=[1])

    def forward(self, x_err_n: torch.Tensor, prompt_n: torch.Tensor) -> torch.Tensor:
        """Normalized in, normalized out: [B, T+1, n], [B, p, token_dim] -> [B, T-p, token_dim]."""
        return self.project(self.decode(self.tokens(x_err_n, prompt_n)))

    def predict_gains(self, x_err: torch.Tensor, prompt_gains: torch.Tensor) -> torch.Tensor:
        """Raw in, raw out: normalize -> forward -> denormalize. Accepts batched or unbatched inputs."""
        unbatched = x_err.dim() == 2
        if unbatched:
            x_err, prompt_gains = x_err.unsqueeze(0), prompt_gains.unsqueeze(0)
        out = self.denormalize_gains(self(self.normalize_states(x_err), self.normalize_gains(prompt_gains)))
        return out[0] if unbatched else out


class RawGainModel(nn.Module):
    """``GainTransformer.predict_gains`` as a module's forward (what ONNX export traces)."""

    def __init__(self, model: GainTransformer):
        super().__init__()
        self.model = model

    def forward(self, x_err: torch.Tensor, prompt_gains: torch.Tensor) -> torch.Tensor:
        return self.model.predict_gains(x_err, prompt_gains)
