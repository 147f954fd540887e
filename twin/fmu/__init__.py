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


def _write_columns(path: Path, columns: dict[str, tuple[float, ...]]) -> None:
    """A signal CSV (header, then one row per sample, each number as ``repr``: exact)."""
    rows = zip(*columns.values(), strict=True)
    path.write_text(",".join(columns) + "\n" + "".join(
        ",".join(repr(float(v)) for v in row) + "\n" for row in rows), encoding="utf-8")


def _carried_scenario(scenario: Scenario, folder: Path) -> list[Path]:
    """Write the scenario's TOML (and the samples it read from CSV files) into ``folder``;
    returns the files. Refuses a scenario that would not read back equal.

    A CSV disturbance's and a trajectory reference's samples are written next to the TOML
    and its paths name them (relative paths resolve against the FMU's resources/): the FMU
    carries the data the scenario holds, not a path to a file that may change or be absent
    where the FMU runs.
    """
    import dataclasses
    import tomllib

    from twin.config import CsvSignalParams
    from twin.config.dumping import scenario_toml
    from twin.config.loading import scenario_from_mapping
    from twin.fmu import flexjoint_slave

    files = []
    d, r = scenario.disturbance, scenario.reference
    if isinstance(d, CsvSignalParams):
        files.append(folder / flexjoint_slave.DISTURBANCE_FILE)
        _write_columns(files[-1], {"t": d.t, "value": d.value})
        scenario = dataclasses.replace(scenario, disturbance=dataclasses.replace(
            d, path=flexjoint_slave.DISTURBANCE_FILE))
    if r.kind == "trajectory":
        files.append(folder / flexjoint_slave.TRAJECTORY_FILE)
        _write_columns(files[-1], {name: getattr(r, f"trajectory_{name}")
                                   for name in ("t", "r", "r_dot", "r_ddot")
                                   if getattr(r, f"trajectory_{name}")})
        scenario = dataclasses.replace(scenario, reference=dataclasses.replace(
            r, path=flexjoint_slave.TRAJECTORY_FILE))
    path = folder / flexjoint_slave.SCENARIO_FILE
    text = scenario_toml(scenario)
    path.write_text(text, encoding="utf-8")
    back = scenario_from_mapping(tomllib.loads(text), label=str(path))
    if back != scenario:
        differ = [f.name for f in dataclasses.fields(scenario)
                  if getattr(back, f.name) != getattr(scenario, f.name)]
        raise ConfigError(f"twin export-fmu: the scenario must read back equal from the TOML "
                          f"the FMU carries; got a difference in {', '.join(differ)}")
    return [path, *files]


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
        from twin.control.gains import gains_to_dict
        from twin.control.integrity import integrity_report

        # plain text a person can read in the FMU's resources/ and the slave checks on load
        # (the schema's reader, the gains' parser and re-check), never unpickled code
        files = _carried_scenario(scenario, tmp)
        gains_file = tmp / flexjoint_slave.GAINS_FILE
        gains_file.write_text(json.dumps(gains_to_dict(gains), indent=1), encoding="utf-8")
        files.append(gains_file)
        # what the gains passed at export: the FMU re-checks them when it loads
        checked = integrity_report(gains, scenario.plant)
        config = tmp / flexjoint_slave.CONFIG_FILE
        config.write_text(json.dumps({
            "format": flexjoint_slave.CONFIG_FORMAT, "twin_version": twin.__version__,
            "dobc": bool(dobc), "gains_verified": bool(checked["passed"]),
            "sha256": {f.name: flexjoint_slave.file_digest(f) for f in files}}, indent=1),
            encoding="utf-8")
        script = tmp / "flexjoint_slave.py"
        shutil.copyfile(flexjoint_slave.__file__, script)
        built = FmuBuilder.build_FMU(script, dest=tmp / f"{MODEL_NAME}.fmu",
                                     project_files=[config, *files])
        write_with(out, lambda p: shutil.copyfile(built, p))
    return out
