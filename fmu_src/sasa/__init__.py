"""sasa: FMI co-simulation toolkit for spacecraft attitude control with strain-actuated solar arrays."""
import os as _os

# The physics works on matrices of size ~10: a threaded BLAS only costs time, and a process that
# stepped pythonfmu FMUs was seen to abort at exit ("corrupted double-linked list") with threaded
# OpenBLAS. Set before numpy is first imported; an explicit setting wins.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
