"""The paper's pinch grasp on the full LEAP hand (docs/pinch.md): a free object between the index and
thumb pads in Drake's contact, simulated (``grasp``), and what the hand's own measurements make of it
(``estimate``): the squeeze from both fingers' observers, a fall or a slip, the stiffness with its
interval and status. Nothing in ``estimate`` reads the simulation's truth."""

from drake_leap.pinch.grasp import Grasp, pinch_trial, run_grasp

__all__ = ["Grasp", "pinch_trial", "run_grasp"]
