"""Co-simulation FMUs (FMI 2.0 and 3.0) through fmpy: a plant to step, and a lookahead predictor for the filter.

Optional: this module needs ``fmpy`` (``pip install "icl-gym-runtime[fmu]"``); ``import icl_runtime`` does not
import it. Deployment code drives a plant with :class:`FmuPlant` and puts :class:`FmuLookahead` behind a
:class:`~icl_runtime.SafetyFilter`::

    plant = FmuPlant("oven.fmu", inputs=["u"], outputs=["T_heater", "T_product"], step_size=10.0)
    safe = SafetyFilter(constraint, predictor=FmuLookahead(plant), horizon=8, backup=lambda o: 0 * o[:, :1])
    obs = plant.reset()
    for _ in range(100):
        obs = plant.step(safe(obs, controller(obs)).action)

Design (after what fmugym, ModelicaGym and fmpy's issue threads report): the FMU is extracted and its library
loaded **once**; an episode reset is ``fmiReset`` + re-initialisation of the same instance (no
re-instantiation: fmpy's threads report crashes after ~1000 instantiations and a ~2.4x cost), with
``reset_mode="instantiate"`` as the measured fallback for FMUs whose reset is broken. The communication time
is kept here, not read back from the FMU (some FMUs did not reset their time). The lookahead saves the FMU
state, simulates each candidate, and restores it: the live plant is left exactly as it was.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from icl_runtime.errors import RuntimeModelError
from icl_runtime.plants import SimulatorLookahead, rollout_candidates


class FmuError(RuntimeModelError):
    """An FMU that cannot be used as asked: the message names the file and the variable or the FMI call."""


def _fmpy() -> Any:
    try:
        import fmpy
    except ImportError as exc:  # pragma: no cover - fmpy is a dependency of icl-gym
        raise FmuError('icl_runtime.fmu needs fmpy: pip install "icl-gym-runtime[fmu]"') from exc
    return fmpy


def _co_simulation_description(fmpy: Any, path: Path) -> Any:
    """The FMU's model description, refused unless it is an FMI 2.0 / 3.0 co-simulation FMU (FmuError)."""
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:
        raise FmuError(f"{path}: cannot read modelDescription.xml: {exc}") from exc
    if md.coSimulation is None:
        raise FmuError(
            f"{path}: a model-exchange-only FMU (no <CoSimulation>); icl_runtime.fmu steps co-simulation FMUs only"
        )
    if str(md.fmiVersion) not in ("2.0", "3.0"):
        raise FmuError(f"{path}: FMI version expected 2.0 or 3.0, got {md.fmiVersion}")
    return md


def _check_binary(fmpy: Any, path: Path, model_identifier: str, v3: bool) -> None:
    """The FMU carries a shared library for this platform (FmuError naming the ones it has otherwise)."""
    platform = fmpy.platform_tuple if v3 else fmpy.platform
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    lib = f"binaries/{platform}/{model_identifier}{fmpy.sharedLibraryExtension}"
    if lib not in names:
        have = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
        raise FmuError(
            f"{path}: no binary for this platform: expected {lib}, the FMU has binaries for {have or 'none'}"
            " (a source FMU: build it with `icl-gym fmu build` or fmpy's build_platform_binary)"
        )


class FmuPlant:
    """One instance of a co-simulation FMU with named inputs and outputs as numpy vectors.

    ``inputs``/``outputs``: variable names (Real / Float64, scalar). ``parameters``: values set before every
    initialisation. :meth:`reset` takes start values (e.g. drawn initial states); :meth:`step` sets the inputs,
    advances one communication step of ``step_size`` seconds and returns the outputs.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        inputs: Sequence[str],
        outputs: Sequence[str],
        step_size: float,
        parameters: Mapping[str, float] | None = None,
        reset_mode: str = "reset",
        instance_name: str = "icl",
    ) -> None:
        fmpy = _fmpy()
        self.path = Path(path)
        if not self.path.is_file():
            raise FmuError(f"FMU file not found: {self.path}")
        if not zipfile.is_zipfile(self.path):
            raise FmuError(f"{self.path}: not an FMU (an FMU is a zip archive)")
        if reset_mode not in ("reset", "instantiate"):
            raise FmuError(f"reset_mode: expected 'reset' or 'instantiate', got {reset_mode!r}")
        if not (isinstance(step_size, int | float) and np.isfinite(step_size) and step_size > 0):
            raise FmuError(f"step_size: expected a finite number > 0, got {step_size!r}")
        md = _co_simulation_description(fmpy, self.path)
        self.fmi_version = str(md.fmiVersion)
        self._v3 = self.fmi_version == "3.0"
        self.model_description = md
        self.model_identifier = md.coSimulation.modelIdentifier
        _check_binary(fmpy, self.path, self.model_identifier, self._v3)
        self.variables = {v.name: v for v in md.modelVariables}
        self.inputs, self.outputs = list(inputs), list(outputs)
        self.parameters = dict(parameters or {})
        self._vr_in = self._refs(self.inputs, "input", causalities=("input",))
        self._vr_out = self._refs(self.outputs, "output")
        self._vr_par = self._refs(list(self.parameters), "parameter")
        self.step_size, self.reset_mode = float(step_size), reset_mode
        self.can_save_state = bool(md.coSimulation.canGetAndSetFMUstate)  # fmpy's name for FMI 2 and 3
        self._unzip = tempfile.mkdtemp(prefix="icl_fmu_")
        fmpy.extract(str(self.path), unzipdir=self._unzip)
        self._instance_name = instance_name
        self._messages: list[str] = []
        self._fmu: Any = None
        self._out = np.empty(len(self.outputs))
        self._out_c = (ctypes.c_double * len(self.outputs))()
        self._in_c = (ctypes.c_double * len(self.inputs))()
        self.time = 0.0
        self.instantiations = 0
        try:
            self._instantiate()
        except BaseException:
            shutil.rmtree(self._unzip, ignore_errors=True)
            raise

    # ------------------------------------------------------------------ set-up
    def _refs(
        self, names: list[str], what: str, causalities: tuple[str, ...] | None = None
    ) -> Any:
        refs = []
        for n in names:
            v = self.variables.get(n)
            if v is None:
                raise FmuError(
                    f"{self.path}: no variable {n!r} (asked for as {what}); the FMU has {sorted(self.variables)}"
                )
            if v.type not in ("Real", "Float64") or v.dimensions:
                raise FmuError(f"{self.path}: variable {n!r} is {v.type}, expected a scalar Real/Float64 {what}")
            if causalities is not None and v.causality not in causalities:
                raise FmuError(f"{self.path}: variable {n!r} has causality {v.causality!r}, expected {what}")
            refs.append(v.valueReference)
        return (ctypes.c_uint32 * len(refs))(*refs)

    def _log(self, *args: Any) -> None:  # FMI 3 logMessage(env, status, category, message)
        msg = args[-1]
        self._messages.append(msg.decode("utf-8", "replace") if isinstance(msg, bytes) else str(msg))

    def _log2(self, env: Any, name: Any, status: Any, category: Any, message: Any) -> None:
        self._log(message)

    def _fail(self, what: str, exc: BaseException | None = None) -> FmuError:
        said = f"; the FMU said: {' | '.join(self._messages[-3:])}" if self._messages else ""
        detail = f" ({exc})" if exc is not None and not self._messages else ""
        self._messages.clear()
        return FmuError(f"{self.path}: {what} failed{detail}{said}")

    def _instantiate(self) -> None:
        md = self.model_description
        try:
            if self._v3:
                from fmpy.fmi3 import FMU3Slave

                fmu = FMU3Slave(
                    guid=md.instantiationToken,
                    unzipDirectory=self._unzip,
                    modelIdentifier=self.model_identifier,
                    instanceName=self._instance_name,
                )
            else:
                from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

                fmu = FMU2Slave(
                    guid=md.guid,
                    unzipDirectory=self._unzip,
                    modelIdentifier=self.model_identifier,
                    instanceName=self._instance_name,
                )
        except Exception as exc:
            raise self._fail("loading the binary", exc) from exc
        try:
            if self._v3:
                fmu.instantiate(logMessage=self._log)
            else:
                from fmpy.fmi2 import defaultCallbacks

                # Our own logger, not fmpy's formatting proxy: that proxy keeps one global pointer to the last
                # logger it wrapped, which would dangle once this plant is freed. A message's printf arguments
                # are therefore not substituted (icl-gym's plants send ready-made messages).
                cb = fmi2CallbackFunctions()
                cb.logger = fmi2CallbackLoggerTYPE(self._log2)
                cb.allocateMemory = defaultCallbacks.allocateMemory
                cb.freeMemory = defaultCallbacks.freeMemory
                self._callbacks = cb  # keep alive while the instance lives
                fmu.instantiate(callbacks=cb)
        except Exception as exc:
            fmu.freeLibrary()
            raise self._fail("instantiation", exc) from exc
        self._fmu = fmu
        self.instantiations += 1
        self._initialise({})

    def _initialise(self, start: Mapping[str, float]) -> None:
        fmu = self._fmu
        try:
            if not self._v3:
                fmu.setupExperiment(startTime=0.0)
            self._set(self._vr_par, list(self.parameters.values()), "setting parameters")
            if start:
                self._set(self._refs(list(start), "start value"), [float(x) for x in start.values()],
                          "setting start values")
            if self._v3:
                fmu.enterInitializationMode(startTime=0.0)
            else:
                fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        except FmuError:
            raise
        except Exception as exc:
            raise self._fail("initialisation", exc) from exc
        self.time = 0.0

    def _values(self, setting: bool, refs: Any, buf: Any) -> int:
        """``fmi3Get/SetFloat64`` or ``fmi2Get/SetReal`` of ``refs`` through the ctypes buffer ``buf``; the raw
        FMI status (no exception: the callers name what failed)."""
        n = len(buf)
        if self._v3:
            name = "fmi3SetFloat64" if setting else "fmi3GetFloat64"
            return int(self._fmu._functions[name](self._fmu.component, refs, n, buf, n))
        name = "fmi2SetReal" if setting else "fmi2GetReal"
        return int(self._fmu._functions[name](self._fmu.component, refs, n, buf))

    def _set(self, refs: Any, values: Sequence[float], what: str) -> None:
        if values and self._values(True, refs, (ctypes.c_double * len(values))(*values)) > 1:
            raise self._fail(what)

    # ------------------------------------------------------------------ simulation
    def reset(self, start: Mapping[str, float] | None = None) -> np.ndarray:
        """Back to the initial state (with ``start`` values set before initialisation); returns the outputs."""
        if self._fmu is None:
            raise FmuError(f"{self.path}: the plant is closed")
        if self.reset_mode == "instantiate":
            self._free()
            self._instantiate()
            if start:
                self._reinit(start)
        else:
            self._reinit(start or {})
        return self.read()

    def _reinit(self, start: Mapping[str, float]) -> None:
        try:
            self._fmu.reset()
        except Exception as exc:
            raise self._fail("reset", exc) from exc
        self._initialise(start)

    def set_inputs(self, values: Any) -> None:
        u = np.asarray(values, dtype=np.float64).reshape(-1)
        if u.shape != (len(self.inputs),) or not np.all(np.isfinite(u)):
            raise FmuError(
                f"{self.path}: inputs {self.inputs} expected {len(self.inputs)} finite values, got {values!r}"
            )
        for i, x in enumerate(u.tolist()):
            self._in_c[i] = x
        if self._values(True, self._vr_in, self._in_c) > 1:
            raise self._fail(f"setting inputs {self.inputs} = {u.tolist()}")

    def advance(self) -> None:
        """One communication step from the current time (no inputs set, no outputs read)."""
        f = self._fmu._functions
        if self._v3:
            b = ctypes.c_bool()
            t = ctypes.c_double()
            status = f["fmi3DoStep"](
                self._fmu.component, self.time, self.step_size, True,
                ctypes.byref(b), ctypes.byref(b), ctypes.byref(b), ctypes.byref(t),
            )
        else:
            status = f["fmi2DoStep"](self._fmu.component, self.time, self.step_size, 1)
        if status > 1:
            raise self._fail(f"doStep at t = {self.time:g} s (step {self.step_size:g} s)")
        self.time += self.step_size

    def read(self) -> np.ndarray:
        """The outputs now, as a new float64 vector."""
        if self._values(False, self._vr_out, self._out_c) > 1:
            raise self._fail(f"reading outputs {self.outputs}")
        return np.array(self._out_c[:], dtype=np.float64)

    def step(self, inputs: Any) -> np.ndarray:
        """Set the inputs, advance one communication step, return the outputs."""
        self.set_inputs(inputs)
        self.advance()
        return self.read()

    def get(self, names: Sequence[str]) -> np.ndarray:
        """Any scalar Real/Float64 variables by name (slower than :meth:`read`: looks the names up)."""
        out = (ctypes.c_double * len(names))()
        if self._values(False, self._refs(list(names), "variable"), out) > 1:
            raise self._fail(f"reading {list(names)}")
        return np.array(out[:], dtype=np.float64)

    # ------------------------------------------------------------------ FMU state
    def save_state(self) -> tuple[Any, float]:
        """A snapshot of the FMU's full state and the communication time (free it with :meth:`free_state`)."""
        if not self.can_save_state:
            raise FmuError(f"{self.path}: the FMU cannot get and set its state (canGetAndSetFMUstate is false)")
        try:
            state = self._fmu.getFMUState() if self._v3 else self._fmu.getFMUstate()
        except Exception as exc:
            raise self._fail("getting the FMU state", exc) from exc
        return state, self.time

    def restore_state(self, snapshot: tuple[Any, float]) -> None:
        try:
            if self._v3:
                self._fmu.setFMUState(snapshot[0])
            else:
                self._fmu.setFMUstate(snapshot[0])
        except Exception as exc:
            raise self._fail("setting the FMU state", exc) from exc
        self.time = snapshot[1]

    def free_state(self, snapshot: tuple[Any, float]) -> None:
        if self._fmu is not None:
            if self._v3:
                self._fmu.freeFMUState(snapshot[0])
            else:
                self._fmu.freeFMUstate(snapshot[0])

    def serialize_state(self) -> tuple[bytes, float]:
        """The FMU's full state as bytes (``fmiSerializeFMUstate``) and the time: for exact checkpoints."""
        snap = self.save_state()
        try:
            data = self._fmu.serializeFMUState(snap[0]) if self._v3 else self._fmu.serializeFMUstate(snap[0])
        except Exception as exc:
            raise self._fail("serializing the FMU state", exc) from exc
        finally:
            self.free_state(snap)
        return bytes(data), self.time

    def deserialize_state(self, data: bytes, time: float) -> None:
        """Restore a state from :meth:`serialize_state` (of the same FMU)."""
        try:
            state = (
                self._fmu.deserializeFMUState(bytes(data)) if self._v3 else self._fmu.deSerializeFMUstate(bytes(data))
            )
        except Exception as exc:
            raise self._fail("de-serializing the FMU state", exc) from exc
        try:
            self.restore_state((state, float(time)))
        finally:
            self.free_state((state, 0.0))

    # ------------------------------------------------------------------ teardown
    def _free(self) -> None:
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            try:
                fmu.terminate()
            finally:
                fmu.freeInstance()  # also unloads the library

    def close(self) -> None:
        """Free the instance and delete the extracted files (idempotent)."""
        try:
            self._free()
        finally:
            shutil.rmtree(self._unzip, ignore_errors=True)

    def __enter__(self) -> FmuPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


class FmuLookahead(SimulatorLookahead):
    """The filter's plant model: each candidate action simulated on the live FMU from a saved state.

    ``to_inputs`` maps an action to the FMU inputs (default: the action itself); ``observe`` maps the plant's
    outputs to the observation the constraint reads (default: the outputs). The plant is restored after every
    call, bit for bit (its state and its time). Candidates run one after another on the one instance: each is
    a C call per step, so ``K`` candidates x ``horizon`` steps cost ``K * horizon`` doSteps.
    """

    def __init__(
        self,
        plant: FmuPlant,
        *,
        to_inputs: Callable[[np.ndarray], np.ndarray] | None = None,
        observe: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        if not plant.can_save_state:
            raise FmuError(
                f"{plant.path}: FmuLookahead needs an FMU that can get and set its state (canGetAndSetFMUstate)"
            )
        self.plant = plant
        self.to_inputs = to_inputs or (lambda a: a)
        self.observe = observe or (lambda y: y)

    def _run(self, actions: np.ndarray, horizon: int, backup: Any) -> np.ndarray:
        plant = self.plant
        snap = plant.save_state()
        try:
            return rollout_candidates(
                lambda: plant.restore_state(snap),
                lambda a: self.observe(plant.step(self.to_inputs(a))),
                actions,
                horizon,
                backup,
            )
        finally:
            plant.restore_state(snap)
            plant.free_state(snap)
