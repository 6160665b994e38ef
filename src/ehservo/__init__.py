"""ehservo: simulation and control of electro-hydraulic servo systems.

Reproduces and extends M. Mihajlov, V. Nikolić, D. Antić, "Position control of an
electro-hydraulic servo system using sliding mode control enhanced by fuzzy PI
controller", Facta Universitatis (Mech. Eng.) 1(9), 2002, pp. 1217-1230.
"""

from __future__ import annotations

__version__ = "0.1.0"
