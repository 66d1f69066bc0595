import sys

from rssbench.cli import main

sys.exit(main())
