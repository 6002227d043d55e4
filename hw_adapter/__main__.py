import sys

from hw_adapter.node import main

sys.exit(main())
