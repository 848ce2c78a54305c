#!/usr/bin/env python
"""Build the project's FMUs into models/ (or --out DIR).

    python build.py                              # Operator + the built-in cobots
    python build.py --architecture my_cobot.py   # also a cobot declared in your own file
    python build.py --backend native             # plain C FMUs (libc, libm only) into models/native/

Same as ``cobot-fmi build``.
"""

import sys

from cobotfmi.cli import main

if __name__ == "__main__":
    sys.exit(main(["build", *sys.argv[1:]]))
