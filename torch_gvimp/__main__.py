"""``python -m torch_gvimp``: the same command line as ``torch-gvimp``."""
import sys

from .cli import main

sys.exit(main())
