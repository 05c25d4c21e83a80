"""``python -m pantomon_cli``: the ``pantomon`` command."""

import sys

from pantomon_cli.main import main

sys.exit(main())
