"""``python -m lessons list|start|check ...``: the same as ``volgi lesson ...``."""
import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main(["lesson"] + sys.argv[1:]))
