"""Meshcat: the finger pressing the object, live in a browser or saved as a self-contained replay.

    @system
    name: ObjectVisualizer
    input_ports:
    - deformation
"""

import contextlib
import logging

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

OBJECT_PATH = "/drake/grasped_object"


def start_meshcat() -> Meshcat:
    """A Meshcat server bound to localhost only (its URL is meshcat.web_url())."""
    params = MeshcatParams()
    params.host = "localhost"
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)  # not Meshcat's "listening" INFO line: the caller says where it is
    try:
        return Meshcat(params)
    finally:
        drake_log.setLevel(level)


class ObjectVisualizer(LeafSystem):
    """Draws the object as a sphere squeezed along the squeeze axis by its true deformation.

    Ports:
        deformation (input): the object's true deformation, m (the simulated finger's cheat port).
    """

    def __init__(self, meshcat: Meshcat, *, diameter, p_WContact, squeeze_axis_W, period=1 / 32):
        super().__init__()
        self._meshcat, self._D = meshcat, float(diameter)
        self._p, self._n = np.asarray(p_WContact, float), np.asarray(squeeze_axis_W, float)
        # The sphere's z axis along the squeeze axis, so that scaling z squeezes it.
        self._R = RotationMatrix.MakeFromOneVector(self._n, 2)
        meshcat.SetObject(OBJECT_PATH, Sphere(self._D / 2), Rgba(0.95, 0.55, 0.1, 0.6))
        self._deformation = self.DeclareVectorInputPort("deformation", 1)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._draw)
        self.DeclareInitializationPublishEvent(self._draw)

    def _draw(self, context):
        x = min(max(self._deformation.Eval(context)[0], 0.0), 0.9 * self._D)
        t = context.get_time()
        # The far side rests on the thumb: the centre moves by half the deformation.
        centre = self._p + (self._D + x) / 2 * self._n
        self._meshcat.SetTransform(OBJECT_PATH, RigidTransform(self._R, centre), time_in_recording=t)
        self._meshcat.SetProperty(OBJECT_PATH, "scale", [1.0, 1.0, (self._D - x) / self._D], time_in_recording=t)


def add_visualization(builder, finger, meshcat: Meshcat, *, diameter, p_WContact, squeeze_axis_W):
    """Adds Meshcat drawing of the finger block (through its ``query_object`` port) and the object."""
    MeshcatVisualizer.AddToBuilder(builder, finger.GetOutputPort("query_object"), meshcat)
    # The hand is 0.15 m across: look at the object from 0.35 m, across the finger's plane.
    centre = np.asarray(p_WContact) + diameter / 2 * np.asarray(squeeze_axis_W)
    meshcat.SetCameraPose(camera_in_world=centre + np.array([0.05, -0.35, 0.08]), target_in_world=centre)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    drawer = builder.AddNamedSystem(
        "object_visualizer",
        ObjectVisualizer(meshcat, diameter=diameter, p_WContact=p_WContact, squeeze_axis_W=squeeze_axis_W))
    builder.Connect(finger.GetOutputPort("true_deformation"), drawer.get_input_port())
    return drawer


def add_grasp_visualization(builder, pinch_hand, meshcat: Meshcat, centre):
    """Adds Meshcat drawing of the pinch block (``systems.pinch_grasp``): the hand and the free object
    through its ``query_object`` port, and the contact forces at the pads as arrows."""
    from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams

    MeshcatVisualizer.AddToBuilder(builder, pinch_hand.GetOutputPort("query_object"), meshcat)
    params = ContactVisualizerParams()
    params.force_threshold = 0.01  # N: the grip is tenths of a newton
    params.newtons_per_meter = 10.0  # a 1 N force drawn 0.1 m long, the hand's size
    ContactVisualizer.AddToBuilder(builder, pinch_hand.GetOutputPort("contact_results"),
                                   pinch_hand.GetOutputPort("query_object"), meshcat, params)
    centre = np.asarray(centre, float)
    meshcat.SetCameraPose(camera_in_world=centre + np.array([0.0, -0.3, 0.1]), target_in_world=centre)
    meshcat.SetProperty("/Grid", "visible", False)


@contextlib.contextmanager
def recorded_to(meshcat: Meshcat, html_path):
    """Records what ``meshcat`` is shown inside the ``with`` and saves it as a self-contained replay at
    ``html_path`` (an HTML file), also when the run inside raises; with no path, records nothing."""
    if html_path is None:
        yield
        return
    meshcat.StartRecording(set_visualizations_while_recording=True)
    try:
        yield
    finally:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        with open(html_path, "w") as f:
            f.write(meshcat.StaticHtml())
