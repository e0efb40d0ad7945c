"""Print a markdown table of quadrature node counts and polynomial exactness.

    python scripts/quadrature_nodes.py [--dims 2 4 7 14]

(with torch_gvimp installed, e.g. `pip install -e .`, or `PYTHONPATH=.` from the repository root).

Tensor Gauss–Hermite counts are p^dim (computed, not built, so huge rules are listed too); sparse
grids are built to count their merged nodes.
"""

import argparse

from torch_gvimp.quadrature import GaussHermite, SparseGrid, SphericalCubature
from torch_gvimp.quadrature.rules import MAX_NODES


def rows(dims):
    rules = (
        [GaussHermite(p) for p in (2, 3, 4, 6)]
        + [SparseGrid(level) for level in (1, 2, 3)]
        + [SphericalCubature()]
    )
    for rule in rules:
        counts = []
        for dim in dims:
            count = rule.num_nodes(dim)
            mark = "" if count <= MAX_NODES else " (refused)"
            counts.append(f"{count:,}{mark}")
        yield repr(rule), rule.exactness, counts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", type=int, nargs="+", default=[2, 4, 7, 14])
    args = parser.parse_args(argv)
    header = ["rule", "exact degree"] + [f"nodes, dim {d}" for d in args.dims]
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join(["---"] * 2 + ["---:"] * len(args.dims)) + "|")
    for name, exactness, counts in rows(args.dims):
        print("| " + " | ".join([f"`{name}`", str(exactness)] + counts) + " |")
    print(f"\nTensor rules above {MAX_NODES:,} nodes are refused by `nodes()`; use SparseGrid there.")


if __name__ == "__main__":
    main()
