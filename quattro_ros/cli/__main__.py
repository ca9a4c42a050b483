"""``python -m quattro_ros.cli ...`` is ``quattro ...``."""
import sys

from quattro_ros.cli import main

sys.exit(main())
