import sys

from .cli import main

# `python -m raycam ...` is the raycam command: what the files' provenance records (it was
# ".../src/raycam/__main__.py export ...")
sys.argv[0] = "raycam"
sys.exit(main())
