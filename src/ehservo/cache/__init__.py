"""Where compiled code is cached, who may have written it, and what its keys cover.

The ground floor of the package, below :mod:`ehservo._jit` and every layer that compiles:

- :mod:`ehservo.cache.dirs`: the cache root and its checked 0700 directories, ``write_once``
  for generated kernels;
- :mod:`ehservo.cache.keys`: what a key covers (the dependency closure of compiled code), the
  digests, and where numba caches one compiled function;
- :mod:`ehservo.cache.inventory`: what ``ehservo cache info|clear`` shows and removes.

Two kinds of compiled code are cached on disk, both under one ehservo cache root
(``$EHSERVO_CACHE_DIR``, else ``$XDG_CACHE_HOME/ehservo`` = ``~/.cache/ehservo``, else, when that
cannot be created or written, ``$TMPDIR/ehservo-<uid>``):

- ``kernels/ehservo_kernel_<digest>.py``: the generated kernel modules
  (:func:`ehservo.sim.kernel.kernel_for`), with numba's index of their compiled functions in
  ``kernels/__pycache__``;
- ``numba/``: numba's index and object code of every function compiled with
  :func:`ehservo._jit.jit` (package functions under ``numba/ehservo-<version>-<checkout>/``,
  a user's own under ``numba/user/``), see :mod:`ehservo._jit`.

**Trust.** numba loads its index with :mod:`pickle` and a kernel is imported as Python, so a
directory someone else can write into is code execution as you. Every directory of the
chain, from the root down to the one a file is read from, is created 0700 and checked
before anything in it is read (:func:`ehservo.cache.dirs.secure_dir`): it must be owned by you and writable by
no one else, and the root's parents must not let anyone else rename it (owned by you or
root, not group/world-writable unless sticky, like ``/tmp``). A directory failing the check
is refused with a one-line :class:`ehservo.cache.dirs.CacheDirError`; there is no silent fallback from a refused
directory (that would let a planted ``~/.cache/ehservo`` push you into ``/tmp``), only from one
that cannot be created or written.

**Keys.** A cache key covers exactly the sources compiled into the code
(:func:`ehservo.cache.keys.dependencies`):

- modules outside the package and outside the standard library and site-packages (a user's
  laws and plants, and whatever they import, recursively) count whole, at module
  granularity: the file, every object its globals name, every module its ``import``
  statements name;
- package functions count per function: the file a function is defined in, and
  recursively every compiled function, class and module attribute its code names (so
  editing ``analysis/metrics.py`` or a CLI help text changes no key), plus the values of the
  constants it names (numba freezes global constants into the code);
- library code (numpy, numba, the standard library) counts by the numba and Python version
  already in numba's index.

A kernel's file name is the digest of its text and of the dependencies of every component
it is generated for (:func:`ehservo.cache.keys.kernel_digest`), so an edit anywhere in its closure gives a new
kernel and nothing else does.
"""
