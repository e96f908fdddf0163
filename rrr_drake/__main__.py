import sys

from rrr_drake.cli import main

if __name__ == "__main__":  # not when a spawned Dask worker re-imports the main module
    sys.exit(main())
