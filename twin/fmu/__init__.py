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

import pickle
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
        config = tmp / flexjoint_slave.CONFIG_FILE
        from twin.control.integrity import integrity_report

        # what the gains passed at export: the FMU re-checks them when it loads
        checked = integrity_report(gains, scenario.plant)
        with open(config, "wb") as f:
            pickle.dump({"twin_version": twin.__version__, "scenario": scenario,
                         "gains": gains, "dobc": bool(dobc),
                         "gains_verified": bool(checked["passed"])}, f)
        script = tmp / "flexjoint_slave.py"
        shutil.copyfile(flexjoint_slave.__file__, script)
        built = FmuBuilder.build_FMU(script, dest=tmp / f"{MODEL_NAME}.fmu",
                                     project_files=[config])
        write_with(out, lambda p: shutil.copyfile(built, p))
    return out
