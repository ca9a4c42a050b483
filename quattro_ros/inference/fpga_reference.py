"""PyTorch reference for exactly what the HLS kernel computes: ``decode(h)``.

A stack of ``nn.TransformerEncoderLayer`` (post-norm, ReLU, eps 1e-5,
batch_first) applied with a causal mask over all tokens -- the part of
``GainTransformer`` that runs on the FPGA. Used to size and check the kernel
when no trained checkpoint is at hand (random weights, paper configurations).
"""
from __future__ import annotations

import torch
from torch import nn

from quattro_ros.inference.fpga_layout import KernelDims

# The paper's decoder shapes (REFERENCE.md): tokens = 2T+1.
PAPER_DIMS = {
    "cartpole": KernelDims(seq_len=61, d_model=128, n_head=4, d_ff=256, n_layers=3),
    "quadrotor": KernelDims(seq_len=101, d_model=128, n_head=4, d_ff=512, n_layers=3),
}


def causal_mask(n: int) -> torch.Tensor:
    """[n, n] float mask: 0 on and below the diagonal, -inf above (token i sees j <= i)."""
    return torch.triu(torch.full((n, n), float("-inf")), diagonal=1)


class ReferenceDecoder(nn.Module):
    def __init__(self, dims: KernelDims, dropout: float = 0.1):
        super().__init__()
        self.seq_len = dims.seq_len
        self.layers = nn.ModuleList(
            nn.TransformerEncoderLayer(dims.d_model, dims.n_head, dims.d_ff, dropout, activation="relu",
                                       batch_first=True, norm_first=False)
            for _ in range(dims.n_layers))
        self.register_buffer("mask", causal_mask(dims.seq_len), persistent=False)

    def decode(self, h: torch.Tensor) -> torch.Tensor:
        """h [B, L, d] -> [B, L, d]."""
        mask = self.mask if h.shape[1] == self.seq_len else causal_mask(h.shape[1])
        for layer in self.layers:
            h = layer(h, src_mask=mask)
        return h

    forward = decode


def random_decoder(dims: KernelDims, seed: int = 0) -> ReferenceDecoder:
    """A randomly initialised decoder in eval mode, with non-trivial layer-norm affines."""
    torch.manual_seed(seed)
    model = ReferenceDecoder(dims).eval()
    with torch.no_grad():
        for layer in model.layers:
            for norm in (layer.norm1, layer.norm2):
                norm.weight.uniform_(0.5, 1.5)
                norm.bias.uniform_(-0.2, 0.2)
    return model


def torch_decode(model, h) -> torch.Tensor:
    """``model.decode`` in eval mode without gradients, on float32 CPU tensors."""
    h = torch.as_tensor(h, dtype=torch.float32)
    with torch.no_grad():
        return model.decode(h)
