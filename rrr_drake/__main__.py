import sys

from rrr_drake.cli import main

sys.exit(main())
