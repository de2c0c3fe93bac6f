"""The blocks of the paper's diagram, as Drake systems: the finger model (URDF, kinematics, dynamics
queries) and the simulated finger block, the object, the squeeze trajectory, the controller, the
momentum observer and the stiffness estimator. Each keeps its arithmetic in small pure functions that
its LeafSystem calls, so offline analysis runs the same code. ``lifetime`` lets a finished diagram
of Python systems be freed (pydrake 1.51 would keep it).

Imports: pydrake, numpy and each other only; nothing from ``hardware``, ``emulator``, ``analysis`` or
the top-level modules.
"""
