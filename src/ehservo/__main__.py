"""``python -m ehservo ...`` is the ``ehservo`` command."""

import sys

from ehservo.cli import main

sys.exit(main())
