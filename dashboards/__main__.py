import sys

from dashboards.node import main

sys.exit(main())
