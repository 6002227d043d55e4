import sys

from hw_adapter.cli import main

sys.exit(main())
