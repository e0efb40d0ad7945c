"""Block-tridiagonal linear algebra (lowest layer: imports nothing from torch_gvimp)."""
from .blocktridiag import BlockCholesky, BlockTridiag

__all__ = ["BlockTridiag", "BlockCholesky"]
