"""The rig's measurement chain: transducers, converters, computation delay (``[sensing]``).

See :mod:`ehservo.sensing.chain` and ``docs/sensing.md``; shipped profiles are in
``profiles/`` (``ideal``, ``rig``, ``position-only``), each citing its figures.
"""

from ehservo.sensing.chain import SensingConfig, profile_names

__all__ = ["SensingConfig", "profile_names"]
