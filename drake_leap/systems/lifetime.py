"""Python systems that can be freed: pydrake 1.51 keeps them, and the diagrams holding them, for good.

Two references Python's garbage collector cannot see do it (Drake issues 22515, 23161, 24162): an
output port's calculation, stored in C++, holding a bound method of its system; and the C++ diagram
owning its Python systems, which hold their builder and so the diagram. A trial leaked about 3 MB
this way, which a worker running thousands of trials cannot afford. ``weak`` gives C++ callbacks
that hold their system weakly (the system lives as long as its diagram, so as long as a callback can
be called); ``release`` empties a finished diagram's Python systems, so that it is freed.
"""

import weakref

from pydrake.systems.framework import Diagram


def weak(method):
    """``method``, bound to a system, as a callback that holds the system by a weak reference."""
    ref = weakref.WeakMethod(method)

    def callback(*args):
        return ref()(*args)

    return callback


def python_systems(diagram: Diagram):
    """The systems defined in Python anywhere in ``diagram`` (its subdiagrams' too)."""
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from python_systems(system)
        elif not type(system).__module__.startswith("pydrake."):
            yield system


def release(diagram: Diagram):
    """Lets a diagram that is done with be freed: empties its Python systems' attributes (their ports,
    plants and the references that tie them to their builder). The diagram is unusable afterwards."""
    for system in list(python_systems(diagram)):
        vars(system).clear()
