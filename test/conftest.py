"""Settings every test process needs before anything is imported."""
import os

from quattro_ros.tools.executors import RAY_LOCAL_ONLY

# A test's Ray (and the executor's) stays on loopback: no test sends traffic to any other address.
os.environ.setdefault(*RAY_LOCAL_ONLY)
