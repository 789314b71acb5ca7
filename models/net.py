"""ASRN network ``TBSRecon`` (method-spec §5.1–§5.2), one file, nanoGPT style.

Input  ``asm``    (B, C_in, T): flattened source ASM, channel (k·20 + m)·3 + c, then 1200 + (k·9 + n)·3 + c
                                (§5.1).
Input  ``static`` (B, C_s):     target rig = 63 normalised offsets + 180 M_rest (canonical frame, §10.2).
Output ``rot6d``  (B, 90, T):   channel (f·3 + j)·6 + d, the first two rows of each Q_tbs (§0.2), raw, i.e.
                                after the last block's LeakyReLU (§5.2); decode with
                                :func:`models.torch_kinematics.sixd_to_matrix`.

Code-faithful details (§5.2, §10.1 rows 1–2): one static encoder per residual block (2 pointwise convs, each
followed by LeakyReLU(0.2)), 4 residual blocks with a 1×1 skip path, no final FC layer, the last block's
output passes through LeakyReLU. Parameter count for C_in = 1740, C_s = 243: 3,645,178.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class NetConfig:
    c_in: int = 1740  # temporal input channels: 1200 (D^F) + 540 (D^P)
    c_static: int = 243  # static input: 63 offsets + 180 M_rest
    c_out: int = 90  # 5 fingers × 3 joints × 6D
    hidden: int = 256
    static_hidden: int = 128
    n_blocks: int = 4
    kernel: int = 3
    slope: float = 0.2  # LeakyReLU negative slope

    def to_dict(self) -> dict[str, int | float]:
        return asdict(self)


class StaticEncoder(nn.Module):
    """(B, C_s, 1) -> (B, 128, 1): Conv1d(k=1) → LeakyReLU → Conv1d(k=1) → LeakyReLU (§5.2)."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.fc1 = nn.Conv1d(cfg.c_static, cfg.static_hidden, kernel_size=1)
        self.fc2 = nn.Conv1d(cfg.static_hidden, cfg.static_hidden, kernel_size=1)
        self.act = nn.LeakyReLU(cfg.slope)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.act(self.fc2(self.act(self.fc1(s))))
        return out


class ResBlock(nn.Module):
    """LeakyReLU(main(x) + skip(x)), main = conv3 → LReLU → conv3 → LReLU, skip = conv1 (§5.2)."""

    def __init__(self, c_in: int, c_out: int, cfg: NetConfig) -> None:
        super().__init__()
        pad = cfg.kernel // 2
        self.conv1 = nn.Conv1d(c_in, c_out, cfg.kernel, padding=pad)
        self.conv2 = nn.Conv1d(c_out, c_out, cfg.kernel, padding=pad)
        self.skip = nn.Conv1d(c_in, c_out, kernel_size=1)
        self.act = nn.LeakyReLU(cfg.slope)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.act(self.conv2(self.act(self.conv1(x))))
        out: torch.Tensor = self.act(h + self.skip(x))
        return out


class TBSRecon(nn.Module):
    """The anatomy-based semantics reconstruction network (§5.2): (asm, static) -> rot6d."""

    def __init__(self, cfg: NetConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or NetConfig()
        widths_in = [cfg.c_in] + [cfg.hidden] * (cfg.n_blocks - 1)
        widths_out = [cfg.hidden] * (cfg.n_blocks - 1) + [cfg.c_out]
        self.static_encoders = nn.ModuleList(StaticEncoder(cfg) for _ in range(cfg.n_blocks))
        self.blocks = nn.ModuleList(
            ResBlock(ci + cfg.static_hidden, co, cfg) for ci, co in zip(widths_in, widths_out, strict=True)
        )

    def forward(self, asm: torch.Tensor, static: torch.Tensor) -> torch.Tensor:
        B, _, T = asm.shape  # batch, C_in, time
        s = static.unsqueeze(-1)  # (B, C_s, 1)
        x: torch.Tensor = asm
        for encode, block in zip(self.static_encoders, self.blocks, strict=True):
            e = encode(s).expand(B, -1, T)  # (B, 128, 1) -> (B, 128, T); expand keeps T dynamic in ONNX
            x = block(torch.cat([x, e], dim=1))  # (B, C + 128, T) -> (B, C', T)
        return x  # (B, 90, T)


def param_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
