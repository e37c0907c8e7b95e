"""``python -m speechbandit.cli``: the ``speechbandit`` command."""

import sys

from . import main

sys.exit(main())
