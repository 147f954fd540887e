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
    del design["reference"]["step_transition"]  # not hashed outside multi_step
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


def test_multi_step_transition_is_hashed_only_where_it_changes_results(tmp_path):
    spec = load_campaign(_write(tmp_path, '[disturbances.s]\nkind = "step"\namplitude = 0.1\n'
                                          '[references.steps]\nkind = "multi_step"\n'
                                          'set_points = [1.0]\nstep_times = [0.1]\n'
                                          '[references.ramp]\nkind = "ramp"\n'))
    steps, ramp = expand(spec)
    assert steps.design.reference.step_transition == "ramp"

    def rid(run, transition):
        design = dataclasses.replace(run.design, reference=dataclasses.replace(
            run.design.reference, step_transition=transition))
        return run_id("dobc", design, run.error_set, spec.gains)

    # multi_step: the ramp (the default) and the jump give different results, so different
    # ids; on the ramp kind the option does nothing, so it leaves the id alone
    assert rid(steps, "jump") != steps.run_id
    assert rid(ramp, "jump") == ramp.run_id


def _steps_payload_run(transition: str):
    spec = load_campaign("tracking")
    (run,) = [r for r in expand(spec) if r.controller == "dobc" and r.reference == "steps"
              and r.disturbance == "payload"]
    return dataclasses.replace(run, design=dataclasses.replace(
        run.design, reference=dataclasses.replace(run.design.reference,
                                                  step_transition=transition)))


def test_ramped_set_point_changes_keep_the_dobc_within_the_band_under_a_payload():
    """The tracking campaign's DOBC payload run on the set points (docs/references.md).

    With jumps the 1.5 rad step at 45 s saturates the input, conditional anti-windup drops
    the integration that was relearning the new holding voltage, and 3 s later the DOBC is
    still outside the 1 % band; moved at ramp_rate the input barely saturates and it is in.
    """
    ramp = execute_run(_steps_payload_run("ramp"))
    jump = execute_run(_steps_payload_run("jump"))
    band = 0.01 * 25.0  # the campaign's success band, 1 % of y_d
    assert ramp["success"]
    assert ramp["tail_max_abs_tracking_error"] <= band
    assert ramp["tail_max_abs_tracking_error"] < jump["tail_max_abs_tracking_error"]
    assert ramp["saturated_fraction"] < jump["saturated_fraction"]


def test_a_label_equal_to_an_expanded_one_keeps_its_own_design(tmp_path):
    """The expansion serialises each design once, found by its position, not its label: a
    user's own "step@link_torque" (on link_torque, another amplitude) beside "step" on
    channels voltage and link_torque shares the expanded label and channel of "step" there,
    and is still its own design with its own id."""
    spec = load_campaign(_write(tmp_path, 'channels = ["voltage", "link_torque"]\n'
                                          '[disturbances.step]\nkind = "step"\n'
                                          'amplitude = 0.1\n'
                                          '[disturbances."step@link_torque"]\nkind = "step"\n'
                                          'amplitude = 0.3\nchannel = "link_torque"\n'))
    runs = expand(spec)
    got = [(r.disturbance, r.design.disturbance.channel, r.design.disturbance.amplitude)
           for r in runs]
    assert got == [("step", "voltage", 0.1), ("step@link_torque", "link_torque", 0.1),
                   ("step@link_torque@voltage", "voltage", 0.3),
                   ("step@link_torque", "link_torque", 0.3)]
    assert len({r.run_id for r in runs}) == 4
    for r in runs:
        assert r.run_id == run_id(r.controller, r.design, r.error_set, spec.gains)
