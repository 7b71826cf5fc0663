"""Host process of the FMU fuzz test (tests/test_fmu_hardening.py): run as a script.

    python fmu_fuzz_driver.py FMU < sequences.json > results.json

The FMU is loaded with fmpy in this process, so that a crash or an abort of the FMU shows as this
process's exit status and never takes the test runner down. stdin holds
``{"valid": [[f1, ..., f_nw], ...], "sequences": [[op, ...], ...]}``; every op is a list
``[name, *args]``:

    ["setup", start_time]    ["enter"]    ["exit"]    ["terminate"]    ["reset"]
    ["force", wheel (0-based), value]     ["step", current_time, step_size]
    ["set", variable name, value]         ["get"]

Values may be the strings "nan", "inf", "-inf". For each sequence the driver makes a fresh
instance, runs the ops (each op's status and the messages logged during it are recorded), then
resets the instance (or, after fmi2Fatal, frees it and makes a new one) and does the valid run:
setup, init, one step of DT per row of "valid", reading every output after each step. The first
thing the driver does is the same valid run on a fresh instance: the reference. stdout gets one
JSON object: {"reference": outputs, "sequences": [{"calls": [[status, [messages]], ...],
"valid": outputs, "fatal": bool}, ...]}; outputs are lists of float.hex strings (bit-for-bit).
"""

import json
import sys

import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

OK, FATAL = 0, 4


def number(v):
    return float(v) if v in ("nan", "inf", "-inf") else v


class Host:
    def __init__(self, fmu_path):
        self.md = read_model_description(fmu_path)
        self.unzipdir = extract(fmu_path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.outputs = [v.valueReference for v in self.md.modelVariables if v.causality == "output"]
        self.forces = sorted((n for n in self.vr if n.startswith("wheel_force_")),
                             key=lambda n: int(n.rsplit("_", 1)[1]))
        self.dt = float(self.md.defaultExperiment.stepSize)
        self.messages = []
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(self._log)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.n = 0

    def _log(self, env, instance, status, category, message):
        self.messages.append([int(status), (message or b"").decode("utf-8", "replace")])

    def new(self):
        self.n += 1
        fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                        modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=f"fuzz{self.n}")
        fmu.instantiate(callbacks=self._cb, loggingOn=True)
        return fmu

    def call(self, fmu, op):
        """Run one op; returns (status, messages logged during it)."""
        name, args = op[0], [number(a) for a in op[1:]]
        del self.messages[:]
        status = OK
        try:
            if name == "setup":
                fmu.setupExperiment(startTime=args[0])
            elif name == "enter":
                fmu.enterInitializationMode()
            elif name == "exit":
                fmu.exitInitializationMode()
            elif name == "terminate":
                fmu.terminate()
            elif name == "reset":
                fmu.reset()
            elif name == "force":
                fmu.setReal([self.vr[self.forces[int(args[0]) % len(self.forces)]]], [args[1]])
            elif name == "step":
                fmu.doStep(args[0], args[1])
            elif name == "set":
                fmu.setReal([self.vr[op[1]]], [args[1]])
            elif name == "get":
                fmu.getReal(self.outputs)
            else:
                raise ValueError(f"unknown op {name!r}")
        except FMICallException as exc:
            status = int(exc.status)
        return status, list(self.messages)

    def valid_run(self, fmu, rows):
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        vr_in = [self.vr[n] for n in self.forces]
        out, t = [], 0.0
        for row in rows:
            fmu.setReal(vr_in, row)
            fmu.doStep(t, self.dt)
            t += self.dt
            out.append([float(v).hex() for v in fmu.getReal(self.outputs)])
        return out


def main():
    fmu_path = sys.argv[1]
    job = json.load(sys.stdin)
    host = Host(fmu_path)
    fmu = host.new()
    reference = host.valid_run(fmu, job["valid"])
    fmu.terminate()
    fmu.freeInstance()
    results = []
    for ops in job["sequences"]:
        fmu = host.new()
        calls, fatal = [], False
        for op in ops:
            status, msgs = host.call(fmu, op)
            calls.append([status, msgs])
            if status == FATAL:
                fatal = True
                break
        if fatal:
            fmu.freeInstance()
            fmu = host.new()
        else:
            fmu.reset()
        valid = host.valid_run(fmu, job["valid"])
        fmu.terminate()
        fmu.freeInstance()
        results.append({"calls": calls, "valid": valid, "fatal": fatal})
    json.dump({"reference": reference, "sequences": results}, sys.stdout)


if __name__ == "__main__":
    main()
