"""Large Separable Kernel Attention (Lau, Po & Rehman, "Large Separable Kernel Attention:
Rethinking the Large Kernel Attention design in CNN", Expert Syst. Appl. 2024), written
from its definition, and the LSKA-SPPF block of Ren et al. 2024.

LSKA(x) = x * conv1x1(dw_dilated_ks_x1(dw_dilated_1_x_ks(dw_k0_x1(dw_1_x_k0(x)))))

A k x k large-kernel attention decomposed into a depthwise 1 x k0 and k0 x 1 pair (the
local part) and a depthwise dilated 1 x ks and ks x 1 pair (the long-range part), then
a 1 x 1 channel mix.  Kernel table (k: k0, ks, dilation), paddings keep the size:
7: 3, 3, 2;  11: 3, 5, 2;  23: 5, 7, 3;  35: 5, 11, 3;  41: 5, 13, 3;  53: 5, 17, 3.
Shapes: input and output (B, C, H, W).
"""

from __future__ import annotations

import contextlib

import torch
from torch import nn

#: k -> (k0, ks, dilation)
LSKA_KERNELS: dict[int, tuple[int, int, int]] = {
    7: (3, 3, 2),
    11: (3, 5, 2),
    23: (5, 7, 3),
    35: (5, 11, 3),
    41: (5, 13, 3),
    53: (5, 17, 3),
}


class LSKA(nn.Module):
    """Large separable kernel attention over ``dim`` channels with an equivalent k x k kernel."""

    def __init__(self, dim: int, k: int = 11):
        super().__init__()
        if k not in LSKA_KERNELS:
            raise ValueError(f"LSKA kernel size must be one of {sorted(LSKA_KERNELS)}, got {k}")
        k0, ks, dil = LSKA_KERNELS[k]
        p0, ps = (k0 - 1) // 2, (ks - 1) // 2 * dil
        self.k = k
        self.conv0h = nn.Conv2d(dim, dim, (1, k0), padding=(0, p0), groups=dim)
        self.conv0v = nn.Conv2d(dim, dim, (k0, 1), padding=(p0, 0), groups=dim)
        self.conv_spatial_h = nn.Conv2d(
            dim, dim, (1, ks), padding=(0, ps), dilation=dil, groups=dim
        )
        self.conv_spatial_v = nn.Conv2d(
            dim, dim, (ks, 1), padding=(ps, 0), dilation=dil, groups=dim
        )
        self.conv1 = nn.Conv2d(dim, dim, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        attn = self.conv0v(self.conv0h(x))
        attn = self.conv_spatial_v(self.conv_spatial_h(attn))
        return x * self.conv1(attn)


class SPPF_LSKA(nn.Module):  # noqa: N801 - the paper's name
    """SPPF (He et al.; Jocher's fast form) with LSKA after the Concat (Ren et al. 2024).

    cv1 (c1 -> c1/2), three chained k x k max-pools, Concat (2 c1 channels), LSKA,
    cv2 (-> c2).  Shapes (B, c1, H, W) -> (B, c2, H, W).
    """

    def __init__(self, c1: int, c2: int, k: int = 5, lska_k: int = 11):
        super().__init__()
        from ultralytics.nn.modules.conv import Conv  # Conv-BN-SiLU, as SPPF uses

        c_ = c1 // 2
        self.cv1 = Conv(c1, c_, 1, 1)
        self.m = nn.MaxPool2d(kernel_size=k, stride=1, padding=k // 2)
        self.lska = LSKA(c_ * 4, lska_k)
        self.cv2 = Conv(c_ * 4, c2, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = [self.cv1(x)]
        y.extend(self.m(y[-1]) for _ in range(3))
        return self.cv2(self.lska(torch.cat(y, 1)))


_REGISTERED = False


def register() -> None:
    """Make ``LSKA`` and ``SPPF_LSKA`` known to Ultralytics' model parser (idempotent).

    ``ultralytics.nn.tasks.parse_model`` resolves a YAML module name with ``globals()[name]``
    in its own module, so adding the classes to that module's namespace makes them valid
    names in model YAMLs, without editing Ultralytics' files."""
    global _REGISTERED
    if _REGISTERED:
        return
    import ultralytics.nn.tasks as tasks

    tasks.LSKA = LSKA
    tasks.SPPF_LSKA = SPPF_LSKA
    _REGISTERED = True


# Registering on import means a checkpoint unpickling these classes also registers them.
with contextlib.suppress(ImportError):  # no Ultralytics: the modules work in plain PyTorch
    register()
