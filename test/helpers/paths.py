"""Paths of the checkout and the interpreter the tests run with."""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO / 'config'
DEFAULT_CONFIG = CONFIG_DIR / 'default_tyre.yaml'
TABLE1_CONFIG = CONFIG_DIR / 'paper_table1_sidewall.yaml'
BIN = Path(sys.executable).parent
