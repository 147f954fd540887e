"""The FMI 2.0 co-simulation slave of the twin (built into an FMU by :mod:`twin.fmu`).

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access: plant (4), disturbance (5), DOBC (10).

This file is copied into the FMU's ``resources/`` and runs inside the importing tool's
process through pythonfmu's binary: it needs a Python with ``twin`` (and pythonfmu)
installed there. The exported scenario and gains travel as text in ``resources/``:
``twin_fmu_scenario.toml`` (the resolved scenario, as ``twin scenario show`` prints it;
with ``twin_fmu_disturbance.csv`` or ``twin_fmu_trajectory.csv``, the samples of a CSV
disturbance or a trajectory reference), ``twin_fmu_gains.json`` (a gains file, as ``twin
synthesize`` writes it) and ``twin_fmu.json`` (the exporting twin version, the DOBC's start
value, whether the gains passed their check at export, the SHA-256 of each file). Nothing is
unpickled: each file must be the one exported (its digest), the scenario goes through the
schema's reader, the gains through their parser and their re-check, and a file that fails
is refused with the field it names. The digests catch a file changed on its own; whoever
edits the FMU can edit them too, so they are a consistency check, not a signature.

Each ``do_step`` runs the loop contract of :mod:`twin.sim.loop` for step_size/dt physics
steps (step_size must be a whole number of physics steps): at every control tick the
built-in DOBC (if ``dobc_enabled``) samples the state, the command is u = u_DOBC + u_in (or
u_in alone), the plant receives v = sat(u + σ2(t)) with σ2 the scenario's disturbance (if
``disturbance_enabled``), held over each physics step dt of the reference engine. With the
DOBC on and a communication step that is a whole number of control periods, the outputs
equal ``twin simulate`` of the same scenario. The plant parameters are FMI parameters with
units; the DOBC keeps the scenario's nominal design (as a campaign's perturbed runs do).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment

#: The FMU's files in resources/ (module docstring) and the format of the first.
CONFIG_FILE = "twin_fmu.json"
SCENARIO_FILE = "twin_fmu_scenario.toml"
GAINS_FILE = "twin_fmu_gains.json"
DISTURBANCE_FILE = "twin_fmu_disturbance.csv"
TRAJECTORY_FILE = "twin_fmu_trajectory.csv"
CONFIG_FORMAT = "twin-fmu/1"
#: The resource of FMUs exported before the text files (a pickle, never read now).
OLD_CONFIG_FILE = "twin_fmu_config.pkl"


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()

#: FMI parameters: PlantParams field -> (FMI unit, description).
PARAMETERS = {
    "spring_stiffness": ("N.m/rad", "Joint spring elasticity K"),
    "link_inertia": ("kg.m2", "Link inertia F"),
    "link_friction": ("N.m.s/rad", "Link viscous friction H"),
    "rotor_inertia": ("kg.m2", "Rotor inertia J"),
    "flux_linkage": ("Wb", "Permanent-magnet flux linkage psi"),
    "resistance": ("Ohm", "Stator resistance R_s"),
    "inductance": ("H", "q-axis inductance L"),
    "link_mass": ("kg", "Link and load mass M"),
    "link_com": ("m", "Joint-to-centre-of-mass distance l"),
    "gravity_accel": ("m/s2", "Gravitational acceleration g"),
    "voltage_limit": ("V", "Saturation limit of the applied voltage"),
}
#: Outputs: name -> (FMI unit, description).
OUTPUTS = {
    "q": ("rad", "Link angle x1"),
    "q_dot": ("rad/s", "Link angular velocity x2"),
    "q_m": ("rad", "Rotor angle x3"),
    "q_m_dot": ("rad/s", "Rotor angular velocity x4"),
    "i_q": ("A", "q-axis current x5"),
    "q_meas": ("rad", "Measured link angle (sensor model; = q with sensors off)"),
    "q_dot_meas": ("rad/s", "Measured link velocity"),
    "q_m_meas": ("rad", "Measured rotor angle"),
    "q_m_dot_meas": ("rad/s", "Measured rotor velocity"),
    "i_q_meas": ("A", "Measured q-axis current"),
    "u": ("V", "Voltage command held over the last physics step (DOBC + u_in)"),
    "v_applied": ("V", "Applied voltage sat(u + sigma2) over the last physics step"),
    "sigma2": ("V", "Matched disturbance sigma2 over the last physics step"),
    "sigma_hat": ("V", "DOBC disturbance estimate at its last sample"),
}
STATE = ("q", "q_dot", "q_m", "q_m_dot", "i_q")


def _load_resources(folder: Path):
    """The FMU's (config, scenario, gains), each checked as twin checks its own files."""
    import twin
    from twin.config.limits import read_config_json, read_config_text
    from twin.config.loading import _parse, scenario_from_mapping
    from twin.control.gains import load_gains
    from twin.errors import ConfigError, TwinError

    path = folder / CONFIG_FILE
    if not path.exists() and (folder / OLD_CONFIG_FILE).exists():
        raise ConfigError(f"{folder}: this FMU was exported by an earlier twin (its scenario "
                          f"and gains in a pickle, which twin no longer reads); got "
                          f"{OLD_CONFIG_FILE} without {CONFIG_FILE}: export it again")
    config = read_config_json(path, label="FMU config")
    if not isinstance(config, dict) or config.get("format") != CONFIG_FORMAT:
        got = config.get("format") if isinstance(config, dict) else type(config).__name__
        raise ConfigError(f"{path}: format must be {CONFIG_FORMAT!r}; got {got!r}")
    if config.get("twin_version") != twin.__version__:
        raise ConfigError(f"twin version must be {config.get('twin_version')} (the one that "
                          f"exported this FMU); got {twin.__version__}")
    for key in ("dobc", "gains_verified"):
        if not isinstance(config.get(key), bool):
            raise ConfigError(f"{path}: {key} must be true or false; got {config.get(key)!r}")
    # the files were exported together: each must still be the one the config names
    digests = config.get("sha256")
    if not isinstance(digests, dict) or not {SCENARIO_FILE, GAINS_FILE} <= set(digests):
        raise ConfigError(f"{path}: sha256 must give the digest of {SCENARIO_FILE} and "
                          f"{GAINS_FILE}; got {digests!r}")
    for name, digest in digests.items():
        if name not in (SCENARIO_FILE, GAINS_FILE, DISTURBANCE_FILE, TRAJECTORY_FILE):
            raise ConfigError(f"{path}: sha256 must name the FMU's own files; got {name!r}")
        if not (folder / name).is_file() or file_digest(folder / name) != digest:
            raise ConfigError(f"{folder / name} must be the file exported with this FMU "
                              f"(sha256 {digest}); got a changed or missing file")
    path = folder / SCENARIO_FILE
    data = _parse(read_config_text(path, label="FMU scenario"), str(path))
    # each message names the field; the file is said here unless it already is
    try:
        scenario = scenario_from_mapping(data, label=str(path))
    except TwinError as e:
        raise ConfigError(str(e) if str(path) in str(e) else f"{path}: {e}") from e
    return config, scenario, load_gains(folder / GAINS_FILE)


class _UnitReal(Real):
    """pythonfmu's Real with the FMI ``unit`` attribute (declared in UnitDefinitions)."""

    def __init__(self, name: str, unit: str, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return node


class TwinFlexJoint(Fmi2Slave):
    """PMSM-driven flexible joint with an optional built-in DOBC (module docstring)."""

    author = "twin"
    description = ("PMSM-driven single-joint flexible manipulator (Zhou, Lin, Yi, IEEE Access) "
                   "with the DOBC; needs Python with twin installed")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        config, self._scenario, self._gains = _load_resources(Path(self.resources))
        # Nothing is trusted because the file says so: the gains are re-checked (eigenvalues,
        # LMI residuals, shapes) and must pass as they did at export
        from twin.control.integrity import integrity_report

        checked = integrity_report(self._gains, self._scenario.plant)
        if config["gains_verified"] and not checked["passed"]:
            raise RuntimeError(f"gains {self._gains.name!r} must pass the re-check on load, as "
                               f"they did at export; got a failed {checked['failed']!r} check "
                               "(a changed FMU)")
        sim = self._scenario.simulation
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=sim.duration,
                                                    step_size=sim.record_period)
        plant = self._scenario.plant
        for name, (unit, text) in PARAMETERS.items():
            setattr(self, name, float(getattr(plant, name)))
            self.register_variable(_UnitReal(name, unit, causality=Fmi2Causality.parameter,
                                             variability=Fmi2Variability.fixed,
                                             description=f"{text} [{unit}]"))
        self.y_d = float(self._scenario.reference.y_d)
        self.register_variable(_UnitReal("y_d", "rad", causality=Fmi2Causality.parameter,
                                         variability=Fmi2Variability.fixed,
                                         description="Reference target y_d [rad]"))
        self.dobc_enabled = bool(config["dobc"])
        self.disturbance_enabled = True
        self.gravity_enabled = bool(plant.gravity)
        self.sensors_enabled = False
        for name, text in (("dobc_enabled", "Run the built-in DOBC (10)"),
                           ("disturbance_enabled", "Apply the scenario's disturbance sigma2"),
                           ("gravity_enabled", "Gravity term h = -M g l sin(x1)"),
                           ("sensors_enabled", "Controller sees the sensor model (defaults)")):
            self.register_variable(Boolean(name, causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.fixed, description=text))
        self.u_in = 0.0
        self.register_variable(_UnitReal(
            "u_in", "V", causality=Fmi2Causality.input,
            description="Voltage command [V]; with the DOBC on, added to its output"))
        for i, name in enumerate(STATE):
            setattr(self, name, float(sim.x0[i]))
            setattr(self, f"{name}_meas", float(sim.x0[i]))
        for name in ("u", "v_applied", "sigma2", "sigma_hat"):
            setattr(self, name, 0.0)
        for name, (unit, text) in OUTPUTS.items():
            self.register_variable(_UnitReal(name, unit, causality=Fmi2Causality.output,
                                             description=f"{text} [{unit}]"))
        self._stop_time = sim.duration
        self._ready = False

    def to_xml(self, model_options=None) -> Element:
        """pythonfmu's model description plus UnitDefinitions and InitialUnknowns.

        FMI 2.0 requires every unit used to be declared, and every output with initial
        "calculated" listed under ModelStructure/InitialUnknowns (FMPy's validation checks
        both).
        """
        root = super().to_xml(model_options or {})
        structure = root.find("ModelStructure")
        initial = SubElement(structure, "InitialUnknowns")
        for i, v in enumerate(self.vars.values()):
            if v.causality == Fmi2Causality.output:
                SubElement(initial, "Unknown", {"index": str(i + 1)})
        units = sorted({v.unit for v in self.vars.values() if isinstance(v, _UnitReal)})
        node = Element("UnitDefinitions")
        for u in units:
            SubElement(node, "Unit", {"name": u})
        children = list(root)
        at = [c.tag for c in children].index("CoSimulation") + 1
        root.insert(at, node)  # FMI 2.0 order: CoSimulation, UnitDefinitions, ...
        return root

    def setup_experiment(self, start_time, stop_time, tolerance):
        if stop_time is not None and math.isfinite(stop_time):
            self._stop_time = max(float(stop_time), self._scenario.simulation.dt)

    def exit_initialization_mode(self):
        from twin.control.controller import scenario_dobc
        from twin.plant.engines import make_engine
        from twin.plant.model import make_plant
        from twin.plant.sensors import (
            SensorModel,
            SensorParams,
            draw_current_noise,
            noise_generator,
        )
        from twin.sim.trajectory import realize_disturbance

        s = self._scenario
        sim = dataclasses.replace(s.simulation, duration=self._stop_time)
        s = dataclasses.replace(s, simulation=sim,
                                reference=dataclasses.replace(s.reference, y_d=self.y_d))
        true_plant = dataclasses.replace(
            s.plant, gravity=bool(self.gravity_enabled),
            **{name: float(getattr(self, name)) for name in PARAMETERS})
        self._engine = make_engine("reference", make_plant(true_plant), sim.dt)
        self._engine.reset(sim.x0)
        self._limit = true_plant.voltage_limit
        design = make_plant(dataclasses.replace(s.plant, gravity=bool(self.gravity_enabled)))
        # the scenario's reference (re-planned for a changed y_d or gravity), observer and
        # anti-windup, as twin simulate runs them
        self._dobc = scenario_dobc(s, self._gains, design)
        sig = realize_disturbance(s).sigma
        self._sig = sig.tolist() if self.disturbance_enabled else [0.0] * len(sig)
        self._sensor = None
        if self.sensors_enabled:
            p = SensorParams(enabled=True)
            n = sim.n_steps // sim.control_steps + 1
            self._sensor = SensorModel(p, sim.control_period,
                                       draw_current_noise(p, n, noise_generator(sim.seed)))
        self._dt = sim.dt
        self._c_steps = sim.control_steps
        self._k = 0
        self._u = 0.0
        self._ready = True

    def do_step(self, current_time, step_size):
        if not self._ready:
            return False
        ratio = step_size / self._dt
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6 * ratio or self._k + n >= len(self._sig):
            return False  # not a whole number of physics steps, or past the stop time
        step, state = self._engine.step, self._engine.state
        limit, sig, c_steps = self._limit, self._sig, self._c_steps
        u = self._u
        v = 0.0
        for _ in range(n):
            k = self._k
            if k % c_steps == 0:
                x = state()
                y = x if self._sensor is None else list(self._sensor.sample(x, k * self._dt))
                self._y = y
                u = self.u_in + (self._dobc.sample(y) if self.dobc_enabled else 0.0)
            v = u + sig[k]
            if v > limit:  # sat(u + σ2), eq. (1)
                v = limit
            elif v < -limit:
                v = -limit
            step(v)
            self._k = k + 1
        self._u = u
        x = state()
        for name, value in zip(STATE, x, strict=True):
            setattr(self, name, value)
        y = x if self._sensor is None else self._y
        for name, value in zip(STATE, y, strict=True):
            setattr(self, f"{name}_meas", float(value))
        self.u, self.v_applied, self.sigma2 = u, v, sig[self._k - 1]
        self.sigma_hat = self._dobc.sigma_hat if self.dobc_enabled else 0.0
        return all(math.isfinite(c) for c in x)
