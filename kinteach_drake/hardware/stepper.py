"""One 1 kHz controller (a Drake LeafSystem with a periodic discrete
update, e.g. ``teach.ImpactAwareComplianceController`` or
``execute.JointPdPlusController``) run outside a Simulator, one update per
robot cycle: its context is made once, its inputs fixed once and then
updated in place, so a cycle allocates no context."""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator


class SystemStepper:
    """Steps ``system`` one periodic update at a time.

    ``inputs``: {input port name: initial value}; every input port the
    update reads must be given. ``initialize()`` runs the system's
    initialization events with the inputs as they are (the law captures its
    held pose there); ``step(**values)`` sets the named inputs, performs
    one periodic discrete update and returns the output port ``output``
    (a copy)."""

    def __init__(self, system, inputs: dict, output: str):
        self.system = system
        self._simulator = Simulator(system)
        self.context = self._simulator.get_mutable_context()
        self._fixed = {}
        for name, value in inputs.items():
            port = system.GetInputPort(name)
            self._fixed[name] = port.FixValue(
                self.context, np.asarray(value, dtype=float))
        self._output = system.GetOutputPort(output)

    def set_input(self, name: str, value) -> None:
        """Sets input ``name`` in place (GetMutableData tells the context
        that it changed)."""
        self._fixed[name].GetMutableData().get_mutable_value() \
            .SetFromVector(value)

    def initialize(self) -> np.ndarray:
        """Runs the initialization events; returns the output."""
        self._simulator.Initialize()
        return self._output.Eval(self.context).copy()

    def step(self, time: float | None = None, **values) -> np.ndarray:
        """One periodic update with the inputs ``values`` (the others as
        they were); returns the output after it."""
        for name, value in values.items():
            self.set_input(name, value)
        if time is not None:
            self.context.SetTime(time)
        update = self.system.EvalUniquePeriodicDiscreteUpdate(self.context)
        self.context.SetDiscreteState(update)
        return self._output.Eval(self.context).copy()
