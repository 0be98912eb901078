"""``python -m ftcanalysis ...`` is ``ftc ...``."""

from .cli import run

run()
