import sys

from mocapcompress.cli import main

sys.exit(main())
