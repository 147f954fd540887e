"""Campaign axes for the disturbance channel: expansion, run ids, rows, the shipped file."""

from __future__ import annotations

import dataclasses

import pytest

from twin.studies.campaign import execute_run, expand, load_campaign
from twin.studies.campaign.expansion import run_id


def _write(tmp_path, body: str):
    path = tmp_path / "c.toml"
    path.write_text('name = "c"\nscenario = "paper-ah"\ngains = "default-ah"\n'
                    'controllers = ["dobc"]\n' + body + '[simulation]\nduration = 0.2\n',
                    encoding="utf-8")
    return path


def test_channels_axis_applies_each_disturbance_on_each_channel(tmp_path):
    spec = load_campaign(_write(tmp_path, 'channels = ["voltage", "link_torque"]\n'
                                          '[disturbances.step]\nkind = "step"\n'
                                          'amplitude = 0.1\n'
                                          '[disturbances.load]\nkind = "payload"\n'
                                          'mass = 0.02\n'))
    runs = expand(spec)
    got = [(r.disturbance, r.channel, getattr(r.design.disturbance, "channel", None))
           for r in runs]
    assert got == [("step", "voltage", "voltage"), ("step@link_torque", "link_torque",
                                                    "link_torque"),
                   ("load", "payload", None)]  # a payload has no channel: it runs once
    assert len({r.run_id for r in runs}) == 3


def test_unknown_channel_is_refused(tmp_path):
    from twin.errors import ConfigError

    with pytest.raises(ConfigError, match=r"channels must be among voltage, link_torque, "
                                          r"rotor_torque; got 'torque'"):
        load_campaign(_write(tmp_path, 'channels = ["torque"]\n[disturbances.s]\n'
                                       'kind = "step"\namplitude = 0.1\n'))


def test_voltage_channel_leaves_run_ids_as_before(tmp_path):
    """The default channel is not hashed: a design on it has the id it had before channels."""
    spec = load_campaign(_write(tmp_path, '[disturbances.s]\nkind = "step"\namplitude = 0.1\n'))
    (run,) = expand(spec)
    on_link = dataclasses.replace(run.design, disturbance=dataclasses.replace(
        run.design.disturbance, channel="link_torque"))
    assert run_id("dobc", on_link, run.error_set, spec.gains) != run.run_id
    # the canonical record of the voltage design has no channel key at all
    from twin.studies.campaign.expansion import _canonical

    assert "channel" in _canonical(run.design.disturbance)
    import hashlib
    import json

    from twin.control.gains import gains_to_dict
    from twin.studies.campaign.spec import RUN_ID_FORMAT, RUN_ID_LENGTH

    g = gains_to_dict(spec.gains)
    g.pop("name")
    g.pop("info")
    design = _canonical(dataclasses.replace(run.design, name="-", description="",
                                            disturbance=dataclasses.replace(
                                                run.design.disturbance, name="-")))
    del design["disturbance"]["channel"]
    from twin.studies.campaign.expansion import _REFERENCE_OPTION_DEFAULTS

    for name in _REFERENCE_OPTION_DEFAULTS:  # the reference kinds' options, at defaults
        del design["reference"][name]
    payload = {"format": RUN_ID_FORMAT, "controller": "dobc", "design": design, "errors": [],
               "gains": _canonical(g)}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    assert hashlib.sha256(text.encode()).hexdigest()[:RUN_ID_LENGTH] == run.run_id


def test_rows_name_the_channel_and_the_tracking_error(tmp_path):
    spec = load_campaign(_write(tmp_path, '[disturbances.s]\nkind = "step"\namplitude = 0.1\n'
                                          'channel = "rotor_torque"\n'))
    (run,) = expand(spec)
    row = execute_run(run)
    assert row["status"] == "ok"
    assert row["disturbance_channel"] == "rotor_torque"
    assert row["tracking_rms_error"] > 0.0


def test_shipped_unmatched_campaign_covers_every_controller_and_channel():
    spec = load_campaign("unmatched")
    runs = expand(spec)
    assert {r.controller for r in runs} == {"dobc", "k-only", "lqr", "pid", "adrc"}
    assert {r.channel for r in runs} == {"voltage", "link_torque", "rotor_torque", "payload"}
    assert len(runs) == 30


def test_references_axis_repeats_every_run_per_reference(tmp_path):
    spec = load_campaign(_write(tmp_path, '[disturbances.none]\nkind = "none"\n'
                                          '[references.slow]\nkind = "ramp"\nramp_rate = 0.5\n'
                                          '[references.step]\nkind = "step"\n'))
    runs = expand(spec)
    assert [(r.reference, r.reference_kind) for r in runs] == [("slow", "ramp"),
                                                               ("step", "step")]
    # keys not given keep the base scenario's reference
    assert runs[0].design.reference.y_d == spec.base.reference.y_d
    assert runs[0].design.reference.ramp_rate == 0.5


def test_reference_axis_refuses_unknown_keys(tmp_path):
    from twin.errors import ConfigError

    with pytest.raises(ConfigError, match=r"references\.r\.speed is not a known field"):
        load_campaign(_write(tmp_path, '[disturbances.none]\nkind = "none"\n'
                                       '[references.r]\nspeed = 1.0\n'))


def test_shipped_tracking_campaign_crosses_channels_and_references():
    spec = load_campaign("tracking")
    runs = expand(spec)
    assert len(runs) == 5 * 3 * 4
    assert {r.reference_kind for r in runs} == {"ramp", "sine", "multi_step"}
    assert {r.channel for r in runs} == {"voltage", "link_torque", "payload"}
    sine_ff = [r for r in runs if r.reference == "sine-ff"]
    assert {r.design.reference.feedforward for r in sine_ff} == {"model"}
