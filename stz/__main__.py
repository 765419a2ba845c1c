"""``python -m stz solve CASE.toml [--out torque.csv] [--profiles profiles.csv]``"""
import sys

from .cli import main

sys.exit(main())
