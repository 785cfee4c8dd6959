import os

# The CPU is small; keep each test process from oversubscribing it.
os.environ.setdefault("OMP_NUM_THREADS", "2")
