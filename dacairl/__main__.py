import sys

from dacairl.ui.cli import main

sys.exit(main())
