"""The short examples in public docstrings run and print what they say."""
import doctest
import importlib

import pytest

MODULES = ["torch_gvimp.problem", "torch_gvimp.gvi.planner", "torch_gvimp.gvi.evaluate", "torch_gvimp.gpmp2.solver",
           "torch_gvimp.linalg.blocktridiag", "torch_gvimp.scenes.registry", "torch_gvimp.quadrature.rules",
           "torch_gvimp.robots.point"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0
    assert result.attempted > 0, f"{name} has no docstring example"
