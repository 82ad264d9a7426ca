import os

# One BLAS thread: the small matrices here gain nothing from threads, and results stay reproducible.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
