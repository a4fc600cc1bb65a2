"""``python -m volgi_cli``: the ``volgi`` command."""
import sys

from .main import main

sys.exit(main())
