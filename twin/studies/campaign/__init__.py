"""Campaigns: many closed-loop runs over controllers × disturbances × parameter errors × engines.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access; the DOBC of eq. (9), (10),
(17) against the baselines of :mod:`twin.control.baselines`, under the paper's disturbances (5) and
unmodelled ones, with the plant parameters of Table 1 off by a relative error.

Three layers, as elsewhere in `twin`:

- values: :class:`CampaignSpec` (a validated campaign TOML, :func:`load_campaign`) expands
  into :class:`RunSpec` values (:func:`expand`), each with a stable :attr:`RunSpec.run_id`
  (a hash of everything that determines its result);
- a pure worker, :func:`execute_run`: one run -> one result row (a flat dict, :data:`COLUMNS`);
  a run that diverges is a row with ``status = "diverged"``, never a missing row;
- the orchestrator :func:`run_campaign`: runs the pending rows on an executor
  (:class:`LocalExecutor`, a process pool; :class:`DaskExecutor`, a Dask cluster), appends
  them to ``DIR/parts/`` one atomically written part file per batch, and merges them; a
  second call on the same ``DIR`` resumes: rows already in a part file are not run again.

Model error. A run's *controller* is designed for the nominal plant (the DOBC's coefficients
(9)/(10) from the nominal A*, B*, C*; PID and ADRC tuned on the nominal rigid-body model; LQR
solved on the nominal (7)); only the *simulated* plant carries the error
(true value = nominal·(1 + δ)). :func:`controller_for` builds the controller from
:attr:`RunSpec.design` (nominal) and :func:`execute_run` simulates :attr:`RunSpec.simulated`
(perturbed) with it, through ``simulate(..., controller=...)``. A perturbed ``consistent``
plant whose motor can no longer hold the link (m·g·l >= stall torque) is rejected by
:class:`twin.config.PlantParams`; the run is recorded with ``status = "rejected"``.

Dask is optional (the ``dask`` extra) and imported only by :class:`DaskExecutor`; pyarrow is
optional and only used to write ``results.parquet``.

Modules: :mod:`.spec` (constants, columns, the values), :mod:`.loading` (campaign TOML),
:mod:`.expansion` (error sets, run ids, the run list), :mod:`.executors` (the worker and the
executors), :mod:`.store` (the folder: parts, resume, merge; :func:`run_campaign`),
:mod:`.summary` (tables, the report, results files). This package re-exports their public
names. Layer 6 (studies): it may import every layer below (config, plant, control, io, sim),
never :mod:`twin.cli`.
"""

from twin.studies.campaign.executors import DaskExecutor, LocalExecutor, controller_for, execute_run
from twin.studies.campaign.expansion import error_sets, expand, perturbed_plant, run_id
from twin.studies.campaign.loading import available_campaigns, load_campaign
from twin.studies.campaign.spec import (
    CAMPAIGN_FORMAT,
    COLUMN_NAMES,
    COLUMNS,
    DEFAULT_BATCH_SIZE,
    DEFAULT_PERTURBED,
    DEFAULT_SUCCESS_BAND,
    DETERMINISTIC_COLUMNS,
    MANIFEST,
    METRICS,
    PARTS_DIR,
    PERTURBABLE,
    RUN_ID_FORMAT,
    RUN_ID_LENGTH,
    SESSIONS,
    STATUS_DIVERGED,
    STATUS_FAILED,
    STATUS_OK,
    STATUS_REJECTED,
    CampaignSpec,
    ErrorSet,
    ParameterErrors,
    RunSpec,
)
from twin.studies.campaign.store import CampaignResult, load_rows, run_campaign
from twin.studies.campaign.summary import (
    SUMMARY_METRICS,
    acceptance_failures,
    render_summary,
    success_by_error,
    success_by_error_set,
    summary_table,
    write_results,
)

__all__ = [
    "CAMPAIGN_FORMAT",
    "COLUMNS",
    "COLUMN_NAMES",
    "DEFAULT_BATCH_SIZE",
    "DEFAULT_PERTURBED",
    "DEFAULT_SUCCESS_BAND",
    "DETERMINISTIC_COLUMNS",
    "MANIFEST",
    "METRICS",
    "PARTS_DIR",
    "PERTURBABLE",
    "RUN_ID_FORMAT",
    "RUN_ID_LENGTH",
    "SESSIONS",
    "STATUS_DIVERGED",
    "STATUS_FAILED",
    "STATUS_OK",
    "STATUS_REJECTED",
    "SUMMARY_METRICS",
    "CampaignResult",
    "CampaignSpec",
    "DaskExecutor",
    "ErrorSet",
    "LocalExecutor",
    "ParameterErrors",
    "RunSpec",
    "acceptance_failures",
    "available_campaigns",
    "controller_for",
    "error_sets",
    "execute_run",
    "expand",
    "load_campaign",
    "load_rows",
    "perturbed_plant",
    "render_summary",
    "run_campaign",
    "run_id",
    "success_by_error",
    "success_by_error_set",
    "summary_table",
    "write_results",
]
