"""A 3-D web viewer of plans (viser): ``torch-gvimp view RESULT.npz`` or ``torch_gvimp.view(result)``.

:class:`PlanViewer` and :func:`view` are imported on first use, so ``torch_gvimp.cli`` (which
registers the ``view`` and ``export`` commands from :mod:`torch_gvimp.viewer.cli`) stays quick to load.
"""
__all__ = ["PlanViewer", "view"]


def __getattr__(name):
    if name in __all__:
        from . import app
        return getattr(app, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
