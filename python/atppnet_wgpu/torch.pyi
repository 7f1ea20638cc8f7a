import torch

class ChamferDistance(torch.nn.Module):
    def forward(self, xyz1: torch.Tensor, xyz2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]: ...
