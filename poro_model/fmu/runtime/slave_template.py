"""FMI 2.0 co-simulation slave of the track-ground system (pythonfmu), run time: numpy only.

This file is a template. ``poro_model.fmu.build.build_fmu`` renders it into one self-contained
module per FMU: the ``from kernels import ...`` line below is replaced by the source of
``fmu_src/kernels.py`` and the class name ``PoroTrackSlave`` by a unique name, which pythonfmu
uses as module name, model identifier and binary name, so that two FMUs load in one process.

Algorithm (overlap-add of precomputed step responses, see kernels.py for the format): each
step's wheel forces F are spread over the future steps they act on and summed into future
accumulators; the outputs at the end of a step are the accumulators' current entries, and
rail_free_displacement the next entries before the next forces are added.
- rail and ballast: the memory is split at a block length B (kernels.choose_block). The head
  (lags < B) is applied at every step (one matrix-vector product and one add); the tail (lags
  >= B) is applied once per block of B steps by one FFT convolution of the block's forces. Its
  first entries are for the step after the block, so every output is exact (up to round-off).
- soil: at every step, the kernel rows of each (observer, wheel) pair are interpolated linearly at
  the pair's xi and added; steps at which no wheel is within an observer's xi range add nothing.
The accumulators are "sliding" buffers of 2 W steps (W >= n_mem + B, a multiple of B): contiguous
adds, and every W steps the upper half is moved down (amortised O(1)). Memory is flat.

Error reporting. pythonfmu (0.7) produces only three statuses from Python: fmi2OK, fmi2Discard
(do_step returned False) and fmi2Fatal (any Python exception; its native side then drops its
references to the Python instance while still holding the pointers, and drops them again in
fmi2FreeInstance/fmi2Reset). There is no way to return fmi2Error. The mapping used here:

* a refused communication step (wrong FMI state: before exitInitializationMode, in
  initialization mode, after terminate; a non-finite or out-of-range input; a NaN, infinite or
  unexpected current time; a step size that is not a whole number of the kernels' dt) returns
  fmi2Discard with the reason logged at status fmi2Error; nothing is advanced, so the host can
  correct the call and repeat it. No exception is raised, so nothing is parked (no leak).
* fmi2SetReal of a wheel force that is not finite or exceeds MAX_FORCE logs the variable and the
  value at status fmi2Error and stores nothing (the previous value is kept); it returns fmi2OK,
  because the only other status pythonfmu allows is fmi2Fatal, which would end an instance the
  host can still use. The input is marked invalid and every doStep is refused (fmi2Discard)
  until a valid value is set.
* enterInitializationMode / exitInitializationMode / setupExperiment in the wrong state are
  logged at status fmi2Error and ignored (fmi2OK, for the same reason); the doStep that follows
  is then refused.
* a parameter that does not match the build (at exitInitializationMode), a fixed parameter set
  after initialization and an output set by the host raise: fmi2Fatal. Every entry point is
  guarded: on an exception it first parks one extra reference to the instance, its log queue
  and its class (_NATIVE_KEEPALIVE), which keeps the host alive.

A communication step of m whole kernel steps (m = 1 .. MAX_SUBSTEPS) is done as m steps with
the wheel forces held.

GUID / instantiation token: not checked here, because pythonfmu (0.7.0) never hands it to the
slave. Its fmi2Instantiate receives fmuGUID but calls the slave class with the keyword arguments
instance_name, resources, logger and visible only (its C++ wrapper, fmi2.cpp and
PySlaveInstance.cpp); nothing on the Python side sees the host's GUID. (An exception raised in
__init__ would make that fmi2Instantiate log it at fmi2Fatal and return NULL, so a check is one
line once pythonfmu passes the GUID.) The native runtime checks it against resources/token.txt.
"""

import io
import json
import os
import sys
from functools import partial

import numpy as np
from kernels import KERNEL_FILE_NAME, KernelFileError, load_kernels  # @@KERNELS@@
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status
from pythonfmu.logmsg import LogMsg

_STATE_FORMAT = 1
VARIABLES_FILE_NAME = "variables.json"
_SPEED_RTOL = 1e-9
_POSITION_RTOL = 1e-9   # relative to max(1 m, |build value|)
_STEP_RTOL = 1e-9       # communication step size vs the kernels' dt
_TIME_RTOL = 1e-3       # current communication point vs the expected one, relative to dt
MAX_FORCE = 1e9         # [N] largest |wheel force| accepted (a wheel load is ~1e5 N)
MAX_SUBSTEPS = 100000   # largest communication step, in kernel steps
MAX_TIME = 1e9          # [s] largest |communication point|

_ERROR_CATEGORY = "logStatusError"
_MAX_MESSAGES = 256      # distinct logged texts per instance, see PoroTrackSlave._report
_SUMMARY = {"refused": "call refused (the same kind of refusal as logged before; the further "
                       "distinct messages of this instance are not repeated in full)"}

_KERNEL_CACHE = {}       # kernel file (path, mtime, size) -> Kernels, shared by the instances
_NATIVE_KEEPALIVE = []   # see the module docstring


def _kernels_for(resources):
    path = os.path.join(resources, KERNEL_FILE_NAME)
    try:
        st = os.stat(path)
    except OSError as e:
        raise KernelFileError(f"kernel file not found in the FMU resources: {path} ({e})") from None
    key = (path, st.st_mtime_ns, st.st_size)
    k = _KERNEL_CACHE.get(key)
    if k is None:
        k = load_kernels(path)
        _KERNEL_CACHE[key] = k
    return k


def _variable_table(resources):
    path = os.path.join(resources, VARIABLES_FILE_NAME)
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)["variables"]
    except (OSError, ValueError, KeyError) as e:
        raise KernelFileError(f"variable table not readable in the FMU resources: {path} ({e})") from None


def _guarded(method):
    def entry_point(self, *args):
        try:
            return method(self, *args)
        except BaseException:
            _NATIVE_KEEPALIVE.append((self, self.log_queue, type(self)))
            raise
    entry_point.__name__ = method.__name__
    entry_point.__doc__ = method.__doc__
    return entry_point


class PoroFMUError(RuntimeError):
    """A refused request (bad parameter, wrong use); its reason has been logged."""


class PoroTrackSlave(Fmi2Slave):

    author = "poro-model"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        K = _kernels_for(self.resources)
        self._K = K
        self._vs = getattr(K, "variable_speed", False)
        nw, no, n_mem = K.nw, K.no, K.n_mem
        speed_text = (f"speed an input in [{K.speed_min:.6g}, {K.speed_max:.6g}] m/s" if self._vs
                      else f"speed = {K.speed:.6g} m/s")
        rails = getattr(K, "rails", 1)
        wheels = f"{nw} wheel(s)" if rails == 1 else f"two rails, {nw // 2} wheel(s) on each"
        self.description = (
            f"Railway track-ground system, {wheels}, {no} ground observer(s); precomputed step "
            f"responses: dt = {K.dt:.6g} s (fixed communication step), {speed_text}, "
            f"memory {n_mem} steps. Forces and displacements downward positive, SI units.")
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=K.dt)

        # --- state ---
        self._speed = [K.speed]
        self._wheel_position = K.wheel_position.tolist()
        self._observer_x = K.observer_x.tolist()
        self._observer_y = K.observer_y.tolist()
        self._forces = [0.0] * nw
        self._preload = [0.0] * nw  # wheel_preload parameters: static forces acting before the start
        self._position = [0.0]  # train_position output
        if self._vs:
            W = n_mem
            self._hist_F = np.zeros((n_mem, nw))   # pulse of step m at row m % n_mem: forces,
            self._hist_X = np.zeros(n_mem)         # mid-step train position,
            self._hist_c = np.zeros(n_mem)         # speed
            self._pred = None                      # (n, speed, free rail, free ballast, C rail, C ballast)
            self._bad_speed = None
            self._track = np.zeros((1, 1))
            self._block = np.zeros((1, 1))
        else:
            W = K.window
            self._track = np.zeros((2 * W, 2 * nw))   # rail | ballast, row = future step
            self._block = np.zeros((K.block, nw))     # forces of the current block
        self._W = W
        self._soil = np.zeros((no, 2 * W))        # row = observer, column = future step
        self._p = 0            # buffer row of the current step
        self._n = 0            # steps done (variable speed: including the preload's history)
        self._n_pre = 0        # of them, steps taken before the start (the preload's history)
        self._t0 = None        # time of the first step
        self._start = 0.0      # start time of the experiment (setupExperiment)
        self._phase = "instantiated"   # -> "initialization" -> "stepping" -> "terminated"
        self._initialized = False
        self._bad_inputs = {}  # wheel index -> refused value (doStep refused while not empty)
        self._messages = {}    # logged texts, see _report
        self._params_ok = True
        # outputs: rail (nw), ballast (nw), soil (no), free rail (nw); one list updated in place
        self._y = [0.0] * (3 * nw + no)
        self._compliance = K.compliance.ravel().tolist()

        # --- scratch arrays of the step (no allocation of large temporaries per step) ---
        if not self._vs:
            self._head_tmp = np.empty(K.block * 2 * nw)
            self._head_tmp2d = self._head_tmp.reshape(K.block, 2 * nw)
            self._soil_contrib = np.empty((no, 1, n_mem))
        self._setup_geometry()

        # --- variables: the table the builder wrote (poro_model.fmu.variables), in its order ---
        table = _variable_table(self.resources)
        storage = {"speed": self._speed, "wheel_position": self._wheel_position,
                   "observer_x": self._observer_x, "observer_y": self._observer_y,
                   "wheel_force": self._forces, "rail_compliance": self._compliance,
                   "train_position": self._position, "wheel_preload": self._preload}
        y_offset = {"rail_displacement": 0, "ballast_displacement": nw, "soil_displacement": 2 * nw,
                    "rail_free_displacement": 2 * nw + no}
        counters = {}
        causality = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
                     "output": Fmi2Causality.output}
        for var in table:
            group = var["group"]
            index = counters.get(group, 0)
            counters[group] = index + 1
            kw = {}
            if var["causality"] == "parameter":
                values = storage[group]
                getter = partial(list.__getitem__, values, index)
                setter = self._parameter_setter(values, index, var["name"])
                kw["variability"] = Fmi2Variability.fixed
            elif var["causality"] == "input":
                getter = partial(list.__getitem__, storage[group], index)
                setter = (self._speed_setter() if group == "speed"
                          else self._input_setter(storage[group], index, var["name"]))
            else:
                if self._vs and group == "rail_free_displacement":
                    getter = partial(self._predicted, 2, index)
                elif self._vs and group == "rail_compliance":
                    getter = partial(self._predicted, 4, index)
                else:
                    values = storage.get(group, self._y)
                    getter = partial(list.__getitem__, values, y_offset.get(group, 0) + index)
                setter = None
                kw["initial"] = Fmi2Initial.exact
            description = var["description"]
            if group == "speed" and self._vs:
                description += f" [{K.speed_min:.17g}, {K.speed_max:.17g}] m/s"
            elif group == "speed":
                description += f" {K.speed:.17g} m/s (relative tolerance {_SPEED_RTOL:g})"
            self.register_variable(Real(var["name"], causality=causality[var["causality"]],
                                        description=description, getter=getter, setter=setter, **kw))
            if self.vars[len(self.vars) - 1].name != var["name"] or \
                    len(self.vars) - 1 != var["value_reference"]:
                raise KernelFileError(f"variable table: {var['name']} out of order")
        self._real_getters = [v.getter for v in self.vars.values()]
        self._real_setters = [v.setter or self._read_only_setter(v.name) for v in self.vars.values()]

    # ------------------------------------------------------------------ helpers
    def _setup_geometry(self):
        K = self._K
        nw, no = K.nw, K.no
        x0 = np.asarray(self._wheel_position)
        xo = np.asarray(self._observer_x)
        # xi at time t (mid-step): (xo - x0) - speed * t_mid
        self._xi_base = xo[:, None] - x0[None, :]
        self._xi = np.empty((no, nw))
        if self._vs:
            return
        # padded row index of (observer j, grid point k) is (j + no s) (n_xi + 3) + k, s the
        # kernel set of the contact (0; two rails: its rail side); rows k and k+1
        sets = np.arange(no)[:, None] + no * K.contact_side[None, :]          # (no, nw)
        self._row_offsets = (sets * (K.n_xi + 3))[:, :, None] + np.array([0, 1])
        self._coef = np.empty((no, nw, 2))
        # time window in which some wheel is within some observer's xi range (outside it the soil
        # kernels are zero and the step adds nothing to the soil accumulator)
        lo, hi = float(K.soil_xi_padded[0]), float(K.soil_xi_padded[-1])
        speed, dt = K.speed, K.dt
        if no == 0:
            self._soil_window = (np.inf, -np.inf)
        elif speed > 0.0:
            self._soil_window = (float(np.min((self._xi_base - hi) / speed)) - 1.5 * dt,
                                 float(np.max((self._xi_base - lo) / speed)) + 0.5 * dt)
        elif np.any((self._xi_base >= lo) & (self._xi_base <= hi)):
            self._soil_window = (-np.inf, np.inf)
        else:
            self._soil_window = (np.inf, -np.inf)

    def _parameter_setter(self, values, index, name):
        def setter(value):
            if self._initialized:
                self._fail(f"parameter {name} has variability 'fixed': it cannot be changed after "
                           f"initialization (got {value!r})")
            values[index] = float(value)
        return setter

    def _input_setter(self, values, index, name):
        bad = self._bad_inputs

        def setter(value):
            if -MAX_FORCE <= value <= MAX_FORCE:   # False for NaN
                values[index] = value
                bad.pop(index, None)
            else:
                bad[index] = value
                self._report(f"fmi2SetReal refused: {name} = {value!r} N is not a finite force of at "
                             f"most {MAX_FORCE:g} N in magnitude; the previous value "
                             f"{values[index]!r} N is kept and doStep is refused until a valid "
                             "value is set")
        return setter

    def _speed_setter(self):
        K = self._K

        def setter(value):
            if K.speed_ok(value):   # False for NaN
                self._speed[0] = value
                self._bad_speed = None
            else:
                self._bad_speed = value
                self._report(f"fmi2SetReal refused: speed = {value!r} m/s is outside this FMU's speed range "
                             f"[{K.speed_min:g}, {K.speed_max:g}] m/s (or not finite); the previous value "
                             f"{self._speed[0]!r} m/s is kept and doStep is refused until a valid speed "
                             "is set")
        return setter

    def _predicted(self, which, index):
        """rail_free_displacement (which = 2) or rail_compliance (4, row-major index) for the
        next step at the current speed input (evaluated when read: direct feedthrough)."""
        return float(np.ravel(self._vs_predict(self._speed[0])[which])[index])

    def _read_only_setter(self, name):
        def setter(value):
            self._fail(f"{name} is an output: it cannot be set (got {value!r})")
        return setter

    def _fail(self, message):
        self._report(message)
        raise PoroFMUError(message)

    def _report(self, message, kind="refused"):
        # pythonfmu 0.7's native side keeps a reference to every logged message string (and to
        # its category) that it never releases. Identical messages are therefore logged as one
        # string object (kept in _messages), the category is a constant, and past
        # _MAX_MESSAGES distinct texts a constant summary per kind is logged instead: the memory
        # held stays bounded however many calls are refused.
        cached = self._messages.get(message)
        if cached is None:
            if len(self._messages) < _MAX_MESSAGES:
                cached = self._messages.setdefault(message, message)
                # pythonfmu passes messages on only when the host enabled logging: say it on
                # stderr too (once per distinct text)
                print(f"[{type(self).__name__} {self.instance_name}] error: {message}",
                      file=sys.stderr, flush=True)
            else:
                cached = _SUMMARY.get(kind, _SUMMARY["refused"])
        self.log_queue.append(LogMsg(Fmi2Status.error, _ERROR_CATEGORY, cached))

    def _check_parameters(self):
        K = self._K
        problems = []
        speed = self._speed[0]
        if self._vs:
            pass
        elif not (speed == K.speed
                or (np.isfinite(speed) and abs(speed - K.speed) <= _SPEED_RTOL * abs(K.speed))):
            problems.append(
                f"speed = {speed!r} m/s differs from the build value {K.speed!r} m/s; this FMU's "
                "responses were computed for that speed only (rebuild the FMU for another speed)")
        for name, values, build in (("wheel_position", self._wheel_position, K.wheel_position),
                                    ("observer_x", self._observer_x, K.observer_x),
                                    ("observer_y", self._observer_y, K.observer_y)):
            for i, (v, b) in enumerate(zip(values, build.tolist())):
                if not (np.isfinite(v) and abs(v - b) <= _POSITION_RTOL * max(1.0, abs(b))):
                    problems.append(
                        f"{name}_{i + 1} = {v!r} m differs from the build value {b!r} m; this "
                        "FMU's responses were computed for the build geometry only (rebuild the FMU "
                        "for another one)")
        for i, v in enumerate(self._preload):
            if not -MAX_FORCE <= v <= MAX_FORCE:    # False for NaN
                problems.append(f"wheel_preload_{i + 1} = {v!r} N is not a finite force of at most "
                                f"{MAX_FORCE:g} N in magnitude")
        return problems

    # ------------------------------------------------------------------ FMI entry points
    def _wrong_state(self, call, allowed):
        if self._phase in allowed:
            return False
        self._report(f"{call} ignored: not allowed in state '{self._phase}' (FMI 2.0 state machine: "
                     f"allowed in {', '.join(repr(a) for a in allowed)})")
        return True

    @_guarded
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if self._wrong_state("fmi2SetupExperiment", ("instantiated",)):
            return
        if not -MAX_TIME <= start_time <= MAX_TIME:
            self._report(f"fmi2SetupExperiment: startTime = {start_time!r} s is not a finite time of "
                         f"at most {MAX_TIME:g} s in magnitude; the start time stays {self._start!r} s")
            return
        self._start = float(start_time)

    @_guarded
    def enter_initialization_mode(self):
        if self._wrong_state("fmi2EnterInitializationMode", ("instantiated",)):
            return
        self._phase = "initialization"

    @_guarded
    def exit_initialization_mode(self):
        if self._wrong_state("fmi2ExitInitializationMode", ("initialization",)):
            return
        problems = self._check_parameters()
        self._params_ok = not problems
        self._initialized = True
        self._phase = "stepping"
        if problems:
            self._fail("invalid parameter(s): " + "; ".join(problems))
        self._setup_geometry()
        if any(self._preload):
            self._preloaded_history()

    def _preloaded_history(self):
        """The state as if the wheel_preload forces had acted over the whole memory before the
        start: the n_mem steps before it are taken with those forces (the wheels then behind
        their positions at t = 0, at the build speed or the speed input's value), and the train
        position starts from zero again (the variable-speed pulse history keeps its ring count,
        the steps before the start are counted in _n_pre). Older pulses are beyond the
        kernels' memory, whose static residual already holds their share of the track's
        deflection."""
        K = self._K
        n_mem, dt = K.n_mem, K.dt
        forces = list(self._forces)
        self._forces[:] = self._preload
        if self._vs:
            self._position[0] = -self._speed[0] * n_mem * dt
            for _ in range(n_mem):
                self._vs_advance(0.0)
            self._n_pre = self._n
        else:
            for m in range(n_mem):
                self._advance(self._start - (n_mem - m) * dt)
            self._n = 0
        self._forces[:] = forces
        self._position[0] = 0.0
        self._pred = None

    @_guarded
    def terminate(self):
        self._phase = "terminated"

    def _refuse_step(self, current_time, step_size):
        """The reason a doStep cannot be done (None if it can), and the number of kernel steps."""
        K = self._K
        dt = K.dt
        if self._phase != "stepping":
            why = {"instantiated": "before fmi2EnterInitializationMode/fmi2ExitInitializationMode",
                   "initialization": "in initialization mode (call fmi2ExitInitializationMode first)",
                   "terminated": "after fmi2Terminate (call fmi2Reset to start again)"}[self._phase]
            return f"not allowed {why}", 0
        if not self._params_ok:
            return "the parameters are invalid (see the initialization error)", 0
        if self._vs and self._bad_speed is not None:
            return (f"invalid input speed = {self._bad_speed!r} m/s (finite, inside this FMU's speed range "
                    f"[{K.speed_min:g}, {K.speed_max:g}] m/s)"), 0
        if self._bad_inputs:
            names = ", ".join(f"wheel_force_{i + 1} = {v!r} N" for i, v in sorted(self._bad_inputs.items()))
            return f"invalid input(s) {names} (finite, |F| <= {MAX_FORCE:g} N)", 0
        if not -MAX_TIME <= current_time <= MAX_TIME:
            return (f"current communication point {current_time!r} s is not a finite time of at most "
                    f"{MAX_TIME:g} s in magnitude"), 0
        m = round(step_size / dt) if 0 < step_size <= MAX_SUBSTEPS * dt * (1 + _STEP_RTOL) else 0
        if m < 1 or abs(step_size - m * dt) > _STEP_RTOL * m * dt:
            return (f"communication step size {step_size!r} s is not a whole number (1 to "
                    f"{MAX_SUBSTEPS}) of the FMU's fixed step {dt!r} s (the responses were computed "
                    "for that step; canHandleVariableCommunicationStepSize is false)"), 0
        t0 = self._start if self._t0 is None else self._t0
        expected = t0 + (self._n - self._n_pre) * dt
        if abs(current_time - expected) > _TIME_RTOL * dt:
            return (f"current communication point {current_time!r} s is not the end of the previous "
                    f"step ({expected!r} s); to go back in time use fmi2SetFMUstate"), 0
        return None, m

    @_guarded
    def do_step(self, current_time, step_size):
        why, m = self._refuse_step(current_time, step_size)
        if why is not None:
            self._report(f"doStep(currentCommunicationPoint = {current_time!r}, communicationStepSize = "
                         f"{step_size!r}) refused: {why}; nothing was advanced")
            return False
        if self._t0 is None:
            self._t0 = current_time
        dt = self._K.dt
        advance = self._vs_advance if self._vs else self._advance
        for i in range(m):
            advance(current_time + i * dt)
        return True

    # ------------------------------------------------------------------ variable speed (format v3)
    def _vs_predict(self, c):
        """(n, c, free rail, free ballast, C rail, C ballast) of the step about to be taken at speed
        c: the end-of-step displacements with zero forces over it, and the compliances (the
        variable-speed convolution, poro_model.receptance.moving)."""
        pred = self._pred
        if pred is not None and pred[0] == self._n and pred[1] == c:
            return pred
        K = self._K
        n, n_mem, dt = self._n, K.n_mem, K.dt
        free = np.zeros((2, K.nw))
        k = min(n, n_mem - 1)
        if k > 0 and K.speed_ok(c):
            lags = np.arange(1, k + 1)
            idx = (n - lags) % n_mem
            X, cs, F = self._hist_X[idx], self._hist_c[idx], self._hist_F[idx]
            s_end = self._position[0] + c * dt
            kt = min(k, K.n_track - 1)          # lags 1..kt have stored track rows
            if kt > 0:
                G = K.pair_values(s_end - X[:kt], lags[:kt], cs[:kt])           # (2, kt, nw, nw)
                free += np.einsum("qlji,li->qj", G, F[:kt])
            w = K.window[lags]
            on = np.flatnonzero(w)
            if on.size:
                for qi, q in enumerate(("rail", "ballast")):
                    R = K.table_at("residual_" + q, cs[on]) * w[on][:, None, None]
                    free[qi] += np.einsum("lji,li->j", R, F[on])
        if K.speed_ok(c):
            Cr, Cb = K.step_matrices(c)
        else:
            Cr = Cb = np.full((K.nw, K.nw), np.nan)
            free[:] = np.nan
        self._pred = (n, c, free[0], free[1], Cr, Cb)
        return self._pred

    def _vs_advance(self, current_time):
        """One kernel step at the current speed input with the current forces."""
        K = self._K
        nw, no, n_mem, dt = K.nw, K.no, K.n_mem, K.dt
        c = self._speed[0]
        F = np.array(self._forces)
        _, _, fr, fb, Cr, Cb = self._vs_predict(c)
        rail, ballast = fr + Cr @ F, fb + Cb @ F
        s0 = self._position[0]
        X = s0 + 0.5 * c * dt
        m = self._n % n_mem
        self._hist_F[m], self._hist_X[m], self._hist_c[m] = F, X, c
        p = self._p
        if no:
            self._soil_scatter(F, X, c, p)
        soil_now = self._soil[:, p].tolist() if no else []
        self._position[0] = s0 + c * dt
        self._n += 1
        self._y[:] = rail.tolist() + ballast.tolist() + soil_now + [0.0] * nw
        p += 1
        W = self._W
        if p == W and no:
            self._soil[:, :W] = self._soil[:, W:]
            self._soil[:, W:] = 0.0
        self._p = 0 if p == W else p

    def _soil_scatter(self, F, X, c, p):
        """Each wheel's new pulse adds g_c(x_o - x_i0 - X, l) F_i to observer o's end of step n + l
        (two rails: the soil kernel of the contact's side)."""
        K = self._K
        hs, n_xs, P = K.soil_xi_step, K.n_xs, K.n_order
        xi = self._xi_base - X                                    # (no, nw)
        u = np.abs(xi) / hs
        for o in range(K.no):
            acc = None
            for i in range(K.nw):
                rows = K.soil_sets[K.contact_side[i]][o]          # (P, n_xs, n_mem)
                if not (u[o, i] <= n_xs - 1) or F[i] == 0.0:
                    continue
                i0 = min(int(u[o, i]), n_xs - 2)
                s = u[o, i] - i0
                s2, s3 = s * s, s * s * s
                w = ((-s3 + 2 * s2 - s) * 0.5, (3 * s3 - 5 * s2 + 2) * 0.5, (-3 * s3 + 4 * s2 + s) * 0.5,
                     (s3 - s2) * 0.5)
                cp = F[i]
                for q in range(P):
                    par = -1.0 if q % 2 else 1.0
                    outer = par if xi[o, i] < 0 else 1.0
                    for t in range(4):
                        j = i0 - 1 + t
                        if j > n_xs - 1:
                            continue
                        a = cp * w[t] * outer * (par if j < 0 else 1.0)
                        acc = a * rows[q, abs(j)] if acc is None else acc + a * rows[q, abs(j)]
                    cp = cp * c
            if acc is not None:
                win = self._soil[o, p:p + K.n_mem]
                np.add(win, acc, out=win)

    def _advance(self, current_time):
        """One kernel step with the current forces, starting at ``current_time``."""
        K = self._K
        dt = K.dt
        n = self._n
        n_mem, nw, no, B = K.n_mem, K.nw, K.no, K.block
        p = self._p
        track = self._track
        F = np.array(self._forces)
        # rail and ballast, head of the memory (lags < B): one matrix-vector product, one add
        np.dot(F, K.head_kernel_t, out=self._head_tmp)
        window = track[p:p + B]
        np.add(window, self._head_tmp2d, out=window)
        track_now = track[p].tolist()
        if K.tail_spectrum is not None:
            b = p % B
            self._block[b] = F
            if b == B - 1:
                # the block is complete: its tail (lags >= B) reaches the steps from the next on
                L = K.tail_fft_len
                spectrum = np.fft.rfft(self._block, n=L, axis=0)
                tail = np.fft.irfft(np.matmul(K.tail_spectrum, spectrum[:, :, None])[:, :, 0],
                                    n=L, axis=0)
                future = track[p + 1:p + n_mem]
                np.add(future, tail[:n_mem - 1], out=future)
        t_lo, t_hi = self._soil_window
        if t_lo <= current_time <= t_hi:
            xi = np.subtract(self._xi_base, K.speed * (current_time + 0.5 * dt), out=self._xi)
            u = np.interp(xi, K.soil_xi_padded, K.soil_index_padded)     # (no, nw), in [0, n_xi+1]
            k = u.astype(np.intp)
            # weights (no, nw, 2) of padded rows k, k+1: F (1 - w), F w
            coef = self._coef
            Fw = np.multiply(np.subtract(u, k, out=u), F, out=u)
            coef[:, :, 1] = Fw
            np.subtract(F, Fw, out=coef[:, :, 0])
            rows = K.soil_rows_padded[(k[:, :, None] + self._row_offsets).reshape(no, 2 * nw)]
            np.matmul(coef.reshape(no, 1, 2 * nw), rows, out=self._soil_contrib)
            swin = self._soil[:, p:p + n_mem]
            np.add(swin, self._soil_contrib[:, 0, :], out=swin)
        soil_now = self._soil[:, p].tolist() if no else []
        free_next = track[p + 1, :nw].tolist()
        self._y[:] = track_now + soil_now + free_next
        p += 1
        W = K.window
        if p == W:   # slide: the future half becomes the present half
            track[:W] = track[W:]
            track[W:] = 0.0
            if no:
                self._soil[:, :W] = self._soil[:, W:]
                self._soil[:, W:] = 0.0
            p = 0
        self._p = p
        self._n = n + 1
        self._position[0] = K.speed * (self._n * dt)

    # The native side calls these on the instance (get/set) and on the class (serialization).
    @_guarded
    def _get_fmu_state(self):
        extra = {}
        if self._vs:
            extra = {"hist_F": self._hist_F.copy(), "hist_X": self._hist_X.copy(), "hist_c": self._hist_c.copy(),
                     "bad_speed": np.nan if self._bad_speed is None else float(self._bad_speed),
                     "has_bad_speed": self._bad_speed is not None}
        return {
            **extra,
            "format": _STATE_FORMAT,
            "class": type(self).__name__,
            "track": self._track.copy(),
            "soil": self._soil.copy(),
            "block": self._block.copy(),
            "position": list(self._position),
            "p": self._p,
            "n": self._n,
            "n_pre": self._n_pre,
            "preload": list(self._preload),
            "t0": np.nan if self._t0 is None else self._t0,
            "initialized": self._initialized,
            "phase": self._phase,
            "start": self._start,
            "params_ok": self._params_ok,
            "speed": list(self._speed),
            "wheel_position": list(self._wheel_position),
            "observer_x": list(self._observer_x),
            "observer_y": list(self._observer_y),
            "forces": list(self._forces),
            "y": list(self._y),
        }

    @_guarded
    def _set_fmu_state(self, state):
        if not isinstance(state, dict) or state.get("format") != _STATE_FORMAT \
                or state.get("class") != type(self).__name__:
            why = state.get("error") if isinstance(state, dict) and "error" in state else \
                "it was not made by this FMU"
            self._fail(f"fmi2SetFMUstate: cannot restore this state: {why}")
        arrays = [(self._track, np.asarray(state["track"])), (self._soil, np.asarray(state["soil"])),
                  (self._block, np.asarray(state["block"]))]
        if self._vs:
            if "hist_F" not in state:
                self._fail("fmi2SetFMUstate: cannot restore this state: it has no speed history")
            arrays += [(getattr(self, "_" + key), np.asarray(state[key])) for key in ("hist_F", "hist_X", "hist_c")]
        if any(mine.shape != theirs.shape for mine, theirs in arrays):
            self._fail("fmi2SetFMUstate: cannot restore this state: its buffers do not fit this FMU")
        for mine, theirs in arrays:
            np.copyto(mine, theirs)
        self._p = int(state["p"])
        self._n = int(state["n"])
        self._n_pre = int(state.get("n_pre", 0))
        self._preload[:] = [float(v) for v in state.get("preload", [0.0] * len(self._preload))]
        t0 = float(state["t0"])
        self._t0 = None if np.isnan(t0) else t0
        self._initialized = bool(state["initialized"])
        phase = str(state.get("phase", "stepping" if self._initialized else "instantiated"))
        self._phase = phase if phase in ("instantiated", "initialization", "stepping",
                                         "terminated") else "stepping"
        self._start = float(state.get("start", 0.0))
        self._bad_inputs.clear()
        self._params_ok = bool(state["params_ok"])
        for name in ("speed", "wheel_position", "observer_x", "observer_y", "forces", "y", "position"):
            getattr(self, "_" + name)[:] = [float(v) for v in state[name]]
        if self._vs:
            self._bad_speed = float(state["bad_speed"]) if bool(state["has_bad_speed"]) else None
            self._pred = None
        self._setup_geometry()

    @staticmethod
    def _fmu_state_to_bytes(state):
        buf = io.BytesIO()
        arrays = {}
        for key, value in state.items():
            arrays[key] = np.asarray(value)
        np.savez(buf, **arrays)
        return buf.getvalue()

    @staticmethod
    def _fmu_state_from_bytes(data):
        # must not raise (the native side would then drop its instance); a bad state is reported
        # by _set_fmu_state
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                state = {}
                for key in npz.files:
                    a = npz[key]
                    state[key] = a.item() if a.ndim == 0 else a
            for key in ("class", "phase"):
                if key in state:
                    state[key] = str(state[key])
            for key in ("speed", "wheel_position", "observer_x", "observer_y", "forces", "y", "position"):
                state[key] = np.asarray(state[key], dtype=np.float64).tolist()
            return state
        except Exception as e:
            return {"error": f"the serialized state cannot be read ({type(e).__name__}: {e})"}

    # Variable access: leaner than pythonfmu's (one list look-up per variable; all variables are
    # Real), guarded like the other entry points.
    def get_real(self, vrs):
        try:
            getters = self._real_getters
            return [getters[vr]() for vr in vrs]
        except BaseException:
            _NATIVE_KEEPALIVE.append((self, self.log_queue, type(self)))
            raise

    def set_real(self, vrs, values):
        try:
            setters = self._real_setters
            for vr, value in zip(vrs, values):
                setters[vr](value)
        except BaseException:
            _NATIVE_KEEPALIVE.append((self, self.log_queue, type(self)))
            raise

    get_integer = _guarded(Fmi2Slave.get_integer)
    set_integer = _guarded(Fmi2Slave.set_integer)
    get_boolean = _guarded(Fmi2Slave.get_boolean)
    set_boolean = _guarded(Fmi2Slave.set_boolean)
    get_string = _guarded(Fmi2Slave.get_string)
    set_string = _guarded(Fmi2Slave.set_string)
