"""``python -m iiwa_mj.cli``: the ``iiwa-mj`` command."""

import sys

from iiwa_mj.cli.main import main

sys.exit(main())
