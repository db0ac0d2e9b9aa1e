import sys

from jaxuw.cli import main

sys.exit(main())
