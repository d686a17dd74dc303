"""symctl: compositional symbolic control with overlapping subsystems.

Implements Meyer, Girard and Witrant, "Compositional abstraction and safety
synthesis using overlapping symbolic models": a problem file is decomposed
into overlapping subsystems, each abstracted into a finite transition system,
each given its maximal safety controller, and the controllers composed (eq. 9).
"""

__version__ = "0.1.0"
