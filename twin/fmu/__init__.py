"""FMI 2.0 co-simulation export of the twin (extra ``twin[fmi]``: pythonfmu builds, FMPy checks).

:func:`build_fmu` packages the plant (4) with the scenario's disturbance (5) and an optional
built-in DOBC (10) as a co-simulation FMU: input ``u_in`` [V], outputs the states and the
measurements, the plant parameters as FMI parameters with units (the slave,
:mod:`twin.fmu.flexjoint_slave`, lists them).

Limitation: the FMU carries Python source, not compiled model code. The importing machine
needs a Python with ``twin`` (same version) and ``pythonfmu`` installed, which pythonfmu's
binary loads; an FMU importer in another process (OpenModelica, Dymola, Simulink) finds it
through that Python's shared library (see pythonfmu's documentation).

Layer 6 (with :mod:`twin.studies`); pythonfmu is imported inside the functions.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

from twin.config import Scenario
from twin.control.gains import Gains
from twin.errors import ConfigError

__all__ = ["MODEL_NAME", "build_fmu"]

#: modelIdentifier of the FMU (the slave class name).
MODEL_NAME = "TwinFlexJoint"


def build_fmu(scenario: Scenario, gains: Gains, out: str | Path, *, dobc: bool = True) -> Path:
    """Write the FMU of ``scenario`` with ``gains`` to ``out`` (atomically); returns ``out``.

    ``dobc`` is the start value of the ``dobc_enabled`` parameter (the built-in DOBC runs;
    the input is then added to its output). The scenario's engine is ignored (the FMU
    steps the reference engine).
    """
    try:
        from pythonfmu import FmuBuilder
    except ImportError as e:
        raise ConfigError("twin export-fmu must have pythonfmu installed (pip install "
                          "'twin[fmi]'); got ImportError") from e
    import twin
    from twin.fmu import flexjoint_slave
    from twin.io import write_with

    out = Path(out)
    if out.suffix != ".fmu":
        raise ConfigError(f"--out must name a .fmu file; got {str(out)!r}")
    with tempfile.TemporaryDirectory(prefix="twin-fmu-") as tmp:
        tmp = Path(tmp)
        from twin.config.dumping import scenario_toml
        from twin.control.gains import gains_to_dict
        from twin.control.integrity import integrity_report

        # plain text a person can read in the FMU's resources/ and the slave checks on load
        # (the schema's reader, the gains' parser and re-check), never unpickled code
        scenario_file = tmp / flexjoint_slave.SCENARIO_FILE
        scenario_file.write_text(scenario_toml(scenario), encoding="utf-8")
        gains_file = tmp / flexjoint_slave.GAINS_FILE
        gains_file.write_text(json.dumps(gains_to_dict(gains), indent=1), encoding="utf-8")
        # what the gains passed at export: the FMU re-checks them when it loads
        checked = integrity_report(gains, scenario.plant)
        config = tmp / flexjoint_slave.CONFIG_FILE
        config.write_text(json.dumps({
            "format": flexjoint_slave.CONFIG_FORMAT, "twin_version": twin.__version__,
            "dobc": bool(dobc), "gains_verified": bool(checked["passed"])}, indent=1),
            encoding="utf-8")
        script = tmp / "flexjoint_slave.py"
        shutil.copyfile(flexjoint_slave.__file__, script)
        built = FmuBuilder.build_FMU(script, dest=tmp / f"{MODEL_NAME}.fmu",
                                     project_files=[config, scenario_file, gains_file])
        write_with(out, lambda p: shutil.copyfile(built, p))
    return out
