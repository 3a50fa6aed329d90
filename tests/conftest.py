import os
import sys

# tests import their independent reference code (lagrange_reference) from this folder
sys.path.insert(0, os.path.dirname(__file__))
