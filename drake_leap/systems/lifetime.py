"""Lifetimes of Python systems under pydrake 1.51: what keeps a run's memory flat.

A LeafSystem written in Python and added to a diagram is kept alive by its C++ half, which the
diagram owns, and it keeps the diagram alive through pydrake's reference-cycle peers; a Python calc
callback stored in C++ (a bound method or a closure over ``self``) does the same. Python's garbage
collector sees neither link, so every diagram built would stay in memory for good (about 3 MB per
``make_diagram``; drake issues #22515, #24162). Two remedies:

- ``weak_method`` for output-port callbacks: C++ then holds no strong reference to the system;
- ``release_python_systems`` when a diagram's owner is done with it (``station.Station`` does this
  when it is collected): it drops the peers of the Python systems inside, so the diagram can go.
"""

import weakref

from pydrake.systems.framework import Diagram, InputPort, LeafSystem, OutputPort

_PEERS = "_pydrake_internal_ref_cycle_peers"


def weak_method(method):
    """A callback calling ``method`` (a bound method) through a weak reference to its object."""
    ref = weakref.WeakMethod(method)

    def call(*args):
        return ref()(*args)

    return call


def release_python_systems(diagram: Diagram) -> None:
    """Drops the reference-cycle peers of every Python-implemented LeafSystem in ``diagram`` (at any
    depth), so that the diagram and its systems are freed once nothing else holds them. Call it only
    when nothing will use a Python system of the diagram without holding the diagram itself."""
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            release_python_systems(system)
        elif isinstance(system, LeafSystem) and type(system).__module__ != LeafSystem.__module__:
            _drop_peers(system)


def _drop_peers(system):
    """Clears the peers of ``system`` and of its own ports (each port and its system are peers)."""
    peers = system.__dict__.get(_PEERS)
    if not peers:
        return
    linked = list(peers)
    peers.clear()
    for other in linked:
        if isinstance(other, (InputPort, OutputPort)):
            other.__dict__.get(_PEERS, set()).discard(system)
