"""One instance of the track-ground FMU through fmpy's FMU2Slave (fast raw get/set arrays).

Every variable is addressed through the FMU variable table (:mod:`poro_model.fmu.variables`):
single-rail FMUs (contacts = wheels) and two-rail FMUs (contacts = the left wheels, then the
right ones), fixed-speed FMUs (``speed`` a parameter) and variable-speed FMUs (``speed`` an input,
held over the step like the forces).
"""

from __future__ import annotations

import ctypes

import numpy as np

from ..fmu.variables import fmu_variables

__all__ = ["TrackFMU"]


class TrackFMU:
    """The track FMU as the vehicle sees it.

    Attributes (after construction): ``rails`` (1 or 2), ``nw`` (wheels per rail), ``nc``
    (contacts, rails * nw), ``contact_side`` (nc,) 0 left / 1 right (zeros for one rail),
    ``wheel_positions`` (nw,) and ``contact_positions`` (nc,) at t = 0 [m], ``speed`` (the
    start value [m/s]), ``variable_speed`` (speed is an input), ``dt`` [s], the observers.
    After each :meth:`step` the views ``rail``, ``ballast``, ``free`` (nc,), ``compliance``
    (nc, nc), ``soil`` (no,) and ``train_position`` hold the FMU's outputs.
    """

    def __init__(self, fmu_path, unzipdir=None, instance_name="track"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        self.fmu_path = str(fmu_path)
        md = read_model_description(self.fmu_path)
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        start = {v.name: v.start for v in md.modelVariables}
        causality = {v.name: v.causality for v in md.modelVariables}
        self.rails = 2 if "wheel_force_left_1" in self.vr else 1
        n_in = sum(1 for n in self.vr if n.startswith("wheel_force_"))
        self.nw = n_in // self.rails
        self.nc = n_in
        self.no = sum(1 for n in self.vr if n.startswith("soil_displacement_"))
        self.variable_speed = causality.get("speed") == "input"
        kw = {"speed_input": True} if self.variable_speed else {}
        table = fmu_variables(self.nw, self.no, self.rails, **kw)
        # (FMUs built before train_position existed lack it: their train_position reads NaN)
        self.has_train_position = any(v.group == "train_position" and v.name in self.vr for v in table)
        # (and FMUs built before wheel_preload existed start undeformed: has_preload False)
        self.has_preload = all(v.name in self.vr for v in table if v.group == "wheel_preload")

        def names(*groups):
            return [v.name for g in groups for v in table if v.group == g]

        self.dt = float(md.defaultExperiment.stepSize)
        self.speed = float(start["speed"])
        self.contact_positions = np.array([float(start[n]) for n in names("wheel_position")])
        self.wheel_positions = self.contact_positions[:self.nw].copy()
        self.contact_side = np.repeat(np.arange(self.rails), self.nw)
        self.observer_x = np.array([float(start[n]) for n in names("observer_x")])
        self.observer_y = np.array([float(start[n]) for n in names("observer_y")])
        self._own_unzipdir = unzipdir is None
        self.unzipdir = extract(self.fmu_path) if unzipdir is None else str(unzipdir)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.fmu.instantiate()
        nc, no = self.nc, self.no
        vr_in = [self.vr[n] for n in names("wheel_force")] + ([self.vr["speed"]] if self.variable_speed else [])
        out_groups = ["rail_displacement", "ballast_displacement", "soil_displacement",
                      "rail_free_displacement", "rail_compliance"]
        if self.has_train_position:
            out_groups.append("train_position")
        vr_out = [self.vr[n] for n in names(*out_groups)]
        self._n_in = len(vr_in)
        self._vr_pre = [self.vr[n] for n in names("wheel_preload")] if self.has_preload else []
        self._vr_in = (ctypes.c_uint * len(vr_in))(*vr_in)
        self._vr_out = (ctypes.c_uint * len(vr_out))(*vr_out)
        self._n_out = len(vr_out)
        self._in = (ctypes.c_double * len(vr_in))()
        self._out = (ctypes.c_double * len(vr_out))()
        self.inputs = np.ctypeslib.as_array(self._in)
        if self.variable_speed:
            self.inputs[nc] = self.speed
        out = np.ctypeslib.as_array(self._out)
        self.outputs = out
        self.rail = out[:nc]
        self.ballast = out[nc:2 * nc]
        self.soil = out[2 * nc:2 * nc + no]
        self.free = out[2 * nc + no:3 * nc + no]
        self.compliance = out[3 * nc + no:3 * nc + no + nc * nc].reshape(nc, nc)
        self._tp = out[3 * nc + no + nc * nc:]
        self.t = 0.0
        self.n = 0

    @property
    def train_position(self) -> float:
        """The FMU's ``train_position`` [m] after the last step (NaN if the FMU has none)."""
        return float(self._tp[0]) if self._tp.size else float("nan")

    def initialize(self, preload=None) -> None:
        """Set up the experiment at t = 0 and initialize. ``preload`` (nc,) [N]: static contact
        forces taken to have acted since long before t = 0 (the FMU's ``wheel_preload``): the
        track and the ground start deflected under them; None or an FMU without them: an
        undeformed start."""
        f = self.fmu
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        if preload is not None and self.has_preload:
            f.setReal(self._vr_pre, [float(v) for v in np.broadcast_to(preload, (self.nc,))])
        if self.variable_speed:   # the start speed: free and compliance outputs refer to it
            self._set_inputs()
        f.exitInitializationMode()
        self.t, self.n = 0.0, 0
        self.read()

    def read(self) -> None:
        self.fmu.fmi2GetReal(self.fmu.component, self._vr_out, self._n_out, self._out)

    def set_speed(self, speed) -> None:
        """Variable-speed FMU: the speed [m/s] of the next step (set now, so that the free
        displacement and compliance outputs read afterwards refer to it)."""
        if not self.variable_speed:
            if speed != self.speed:
                raise ValueError(f"this FMU is built for {self.speed:g} m/s only (speed is a parameter), "
                                 f"got {speed:g} m/s")
            return
        self.inputs[self.nc] = speed
        self._set_inputs()
        self.read()

    def _set_inputs(self):
        """fmi2SetReal of the inputs; a refused speed (outside the FMU's range) -> ValueError."""
        from fmpy.fmi1 import FMICallException
        f = self.fmu
        try:
            status = f.fmi2SetReal(f.component, self._vr_in, self._n_in, self._in)
        except FMICallException as exc:
            status = exc.status
        if status is not None and status > 1:
            raise ValueError(f"the track FMU {self.fmu_path} refused its inputs{self._speed_note()}; see its log")

    def _speed_note(self):
        return (f" (speed = {self.inputs[self.nc]:g} m/s: outside its speed range?)" if self.variable_speed
                else "")

    def step(self, forces, no_rollback=True) -> None:
        """One communication step with the forces (and speed) held over it; refreshes the output views."""
        self.inputs[:self.nc] = forces
        self._set_inputs()
        f = self.fmu
        from fmpy.fmi1 import FMICallException
        try:
            status = f.fmi2DoStep(f.component, self.t, self.dt, 1 if no_rollback else 0)
        except FMICallException as exc:
            status = exc.status
        if status is not None and status > 1:
            raise ValueError(f"the track FMU {self.fmu_path} refused doStep at t = {self.t:g} s"
                             f"{self._speed_note()}; see its log")
        f.fmi2GetReal(f.component, self._vr_out, self._n_out, self._out)
        self.n += 1
        self.t = self.n * self.dt

    def get_state(self) -> tuple:
        return self.fmu.getFMUstate(), self.n

    def set_state(self, saved) -> None:
        state, n = saved
        self.fmu.setFMUstate(state)
        self.n, self.t = n, n * self.dt

    def free_state(self, saved) -> None:
        self.fmu.freeFMUstate(saved[0])

    def close(self) -> None:
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            if self._own_unzipdir:
                import shutil
                shutil.rmtree(self.unzipdir, ignore_errors=True)
