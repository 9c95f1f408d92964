"""
Whether the compiled kernels run: numba where it is installed, numpy otherwise.

The hot loops have compiled twins, equal to the bit to the numpy code they
stand in for: the simulator's laser, its contact rule's search, the bases'
step, the judge's sums and the vectorised path's link lookup
(:mod:`consensus_sim.kernels`), the avoidance rules' per-beam tests
(:mod:`consensus_agent.avoidance_kernels`) and the no-comm zone test
(:mod:`consensus_agent.geometry_kernels`).
numba is optional (the package's ``fast`` extra, ``pip install numba``) and
imported only where a kernel first runs.  The environment variable
``CONSENSUS_KERNELS`` chooses: ``auto`` (the default: compiled where numba is
installed), ``numba`` (compiled, and an error without numba) or ``numpy``
(never compiled).  A robot's agent node and the fleet host make ``auto`` mean
numpy in their process (:func:`set_auto`): at 10 Hz the numpy rules take a
small fraction of a millisecond of the period, and numba would add about
115 MiB of memory and 0.4 s of start-up to each process.  No ROS import here:
the core stays pure.
"""

import functools
import importlib.util
import os

#: Environment variable choosing the kernels: ``auto`` (default), ``numba`` or ``numpy``.
ENV = 'CONSENSUS_KERNELS'
CHOICES = ('auto', 'numba', 'numpy')
_auto = {'compiled': True}


def set_auto(compiled: bool) -> None:
    """
    Set what ``auto`` (``CONSENSUS_KERNELS`` unset) means in this process.

    True (the default): compiled where numba is installed; False: numpy.
    An explicit ``numba`` or ``numpy`` in the environment still decides.
    """
    _auto['compiled'] = bool(compiled)


@functools.lru_cache(maxsize=1)
def _numba_found() -> bool:
    return importlib.util.find_spec('numba') is not None


def compiled_available() -> bool:
    """Return True when numba is installed (it is imported on first use only)."""
    return _numba_found()


def use_compiled(choice: str = None) -> bool:
    """
    Return True when the compiled kernels are to be used.

    ``choice`` (default: the :data:`ENV` variable, else ``auto``) is one of
    :data:`CHOICES`; ``numba`` without numba installed is an error.
    """
    if choice is None:
        choice = os.environ.get(ENV, '')
    return _decide(choice.strip().lower() or 'auto', compiled_available(), _auto['compiled'])


@functools.lru_cache(maxsize=16)
def _decide(choice: str, available: bool, auto: bool) -> bool:
    if choice not in CHOICES:
        raise ValueError(f'{ENV}={choice!r}: expected one of {", ".join(CHOICES)}')
    if choice == 'numba' and not available:
        raise RuntimeError(f'{ENV}=numba but numba is not installed '
                           '(pip install numba, or the package\'s "fast" extra)')
    if choice == 'auto':
        return available and auto
    return choice == 'numba'


@functools.lru_cache(maxsize=None)
def jit(function):
    """
    Return ``function`` compiled by numba (it compiles on the first call), once.

    The kernels' one set of options: cached on disk, numpy's error model
    (x / 0 is inf, 0 / 0 nan, as in numpy), no fastmath (IEEE arithmetic in
    the order written), the GIL released.
    """
    import numba                        # the 'fast' extra, only where it is used
    return numba.njit(cache=True, error_model='numpy', nogil=True)(function)


def describe() -> str:
    """Return which kernels run, for reports: ``numba 0.68.1`` or ``numpy``."""
    if not use_compiled():
        return 'numpy'
    import numba                        # the 'fast' extra, only where it is used
    return f'numba {numba.__version__}'


__all__ = ['CHOICES', 'compiled_available', 'describe', 'ENV', 'jit', 'set_auto',
           'use_compiled']
