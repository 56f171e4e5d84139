"""Closed-loop control: the controller interface, the model-based controller, the loop.

Modules: :mod:`~quadsim.control.config` (the ``[control]`` table of a gait file),
:mod:`~quadsim.control.interface` (what a controller implements),
:mod:`~quadsim.control.model_controller` (the balance-QP and eq. 9 controller),
:mod:`~quadsim.control.balance`, :mod:`~quadsim.control.swing`,
:mod:`~quadsim.control.command` (its parts) and :mod:`~quadsim.control.loop` (the closed-loop
simulation). Nothing is imported here, so that :mod:`quadsim.gait` can read the
configuration without loading the controller.
"""
