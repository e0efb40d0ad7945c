import os
import sys

# tests import shared helpers from each other (e.g. test_gpmp2 uses test_gvi's closed forms)
sys.path.insert(0, os.path.dirname(__file__))
