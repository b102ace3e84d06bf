"""Typed results of a study run and their Parquet dataset.

One row per run: the spec's fields, then :class:`RunMetrics` (every task), then the task's own
outcome (:class:`MelodyOutcome`, :class:`RailwayOutcome`; null for the other tasks). The Arrow
schema is declared from these dataclasses, so every batch file has the same columns and types.

The dataset is a folder of ``part-<hash>.parquet`` files, one per finished batch, each written
to a hidden temporary file and moved into place with ``os.replace`` (readers never see half a
file, and an interrupted study leaves only whole batches). ``<hash>`` is that of the batch's run
ids, so writing the same batch again replaces its file instead of adding rows.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
import typing
from dataclasses import dataclass
from pathlib import Path

from .spec import RunSpec, digest

NAN = math.nan


@dataclass
class RunMetrics:
    """What a perturbation did to a reproduction, against the same skill, weighting and seed
    without it. Lengths are fractions of the span (the demonstrations' bounding-box diagonal),
    times in seconds; NaN where undefined (no perturbation, never arrived)."""

    lag: float = NAN
    """How far behind the unperturbed run after the perturbation's end (metrics.timing_lag's
    n - t(n), averaged over the longer of the perturbation's duration and settings.lag_window),
    as a fraction of the perturbation's duration (for a hold, 1: delayed by all of it, 0: on
    time; < 0: ahead)."""
    lag_s: float = NAN
    """The same in seconds."""
    lag_movement: float = NAN
    """The same as a fraction of the movement's duration."""
    skipped_fraction: float = NAN
    """metrics.skipped_fraction of the unperturbed run's path after the perturbation began."""
    path_error: float = NAN
    """Mean distance to the demonstrated path from the onset on, per unit of distance travelled."""
    path_error_normal: float = NAN
    """The same for the unperturbed run over the same steps."""
    path_error_max: float = NAN
    """Largest distance to the demonstrated path from the onset on."""
    end_error: float = NAN
    """Distance from the goal at the end of the run."""
    arrived: bool = False
    """Within settings.arrive_tolerance of the goal for the rest of the run."""
    arrival_time: float = NAN
    arrival_time_normal: float = NAN
    arrival_delay: float = NAN
    """arrival_time - arrival_time_normal."""
    onset_s: float = NAN
    """Effective onset and duration (after the seed's jitter), in seconds."""
    duration_s: float = NAN
    movement_s: float = NAN
    """The movement's nominal duration (what a fraction onset is a fraction of)."""
    span: float = NAN
    """The length unit (mm for LASA, m on the WAM)."""


@dataclass
class MelodyOutcome:
    order_correct: typing.Optional[bool] = None
    n_presses: typing.Optional[int] = None
    leave_white_to_reach_red: float = NAN
    """The paper's measure (s)."""
    white_to_red_press_interval: float = NAN
    red_to_blue_press_interval: float = NAN
    interval_change: float = NAN
    """leave_white_to_reach_red minus the unperturbed run's."""


@dataclass
class RailwayOutcome:
    derailed: typing.Optional[bool] = None
    derailment_time: float = NAN
    derailment_s: float = NAN
    max_lateral_load: float = NAN
    """Largest lateral load across the rails (N)."""
    lateral_limit: float = NAN
    max_lateral_deviation: float = NAN
    """Largest lateral deviation of the train's coupling from its path (m)."""
    completed: typing.Optional[bool] = None
    train_arrival_time: float = NAN


SPEC_COLUMNS = [
    ("run_id", "string"), ("skill", "string"), ("task", "string"), ("skill_id", "string"),
    ("weighting", "string"), ("mechanism", "string"), ("knob", "float64"), ("weighting_options", "string"),
    ("perturbation", "string"), ("kind", "string"), ("onset", "float64"), ("duration", "float64"),
    ("unit", "string"), ("perturbation_spec", "string"), ("seed", "int64"),
]
STATUS_COLUMNS = [("status", "string"), ("error", "string"), ("seconds", "float64"), ("formulation", "string")]
"""``formulation``: the stable-systems formulation the skill's learning kept (Skill.stability)."""
OUTCOMES = (RunMetrics, MelodyOutcome, RailwayOutcome)


def _arrow_type(annotation):
    import pyarrow as pa

    text = str(annotation)
    if "bool" in text:
        return pa.bool_()
    if "int" in text:
        return pa.int64()
    return pa.float64()


def schema():
    """The Arrow schema of a result row."""
    import pyarrow as pa

    fields = [pa.field(name, getattr(pa, "string" if t == "string" else t)()) for name, t in SPEC_COLUMNS + STATUS_COLUMNS]
    for cls in OUTCOMES:
        hints = typing.get_type_hints(cls)
        fields += [pa.field(f.name, _arrow_type(hints[f.name])) for f in dataclasses.fields(cls)]
    return pa.schema(fields)


COLUMNS = [name for name, _ in SPEC_COLUMNS + STATUS_COLUMNS] + [
    f.name for cls in OUTCOMES for f in dataclasses.fields(cls)]


def spec_row(run: RunSpec) -> dict:
    p = run.perturbation.perturbation
    timed = p.kind != "none"
    return {"run_id": run.run_id, "skill": run.skill.label, "task": run.skill.task, "skill_id": run.skill.skill_id,
            "weighting": run.weighting.label, "mechanism": run.weighting.mechanism, "knob": run.weighting.knob,
            "weighting_options": json.dumps(run.weighting.options, sort_keys=True),
            "perturbation": run.perturbation.label, "kind": p.kind,
            "onset": p.onset if timed else NAN, "duration": p.duration if timed else NAN,
            "unit": p.unit if timed else "", "perturbation_spec": json.dumps(run.perturbation.as_dict(), sort_keys=True),
            "seed": run.seed}


def make_row(run: RunSpec, *outcomes, status: str = "ok", error: str | None = None, seconds: float = NAN,
             formulation: str | None = None) -> dict:
    """A full row: the spec's fields, the status, and the outcomes given (others null)."""
    row = spec_row(run)
    row.update(status=status, error=error, seconds=seconds, formulation=formulation)
    given = {type(o): o for o in outcomes}
    for cls in OUTCOMES:
        values = dataclasses.asdict(given[cls]) if cls in given else {
            f.name: (None if f.default is None or isinstance(f.default, bool) else NAN) for f in dataclasses.fields(cls)}
        if cls is RunMetrics and cls not in given:
            values["arrived"] = None
        row.update(values)
    return row


def failed_row(run: RunSpec, error: BaseException | str, seconds: float = NAN, formulation: str | None = None) -> dict:
    message = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return make_row(run, status="failed", error=message, seconds=seconds, formulation=formulation)


class ResultStore:
    """The Parquet dataset of a study's output folder (``DIR/results``)."""

    def __init__(self, out):
        self.dir = Path(out) / "results"

    def files(self) -> list[Path]:
        return sorted(self.dir.glob("part-*.parquet"))

    def _column(self, name: str, where=None) -> list:
        import pyarrow.parquet as pq

        values = []
        for f in self.files():
            table = pq.read_table(f, columns=[name] + ([where[0]] if where else []))
            if where:
                import pyarrow.compute as pc
                table = table.filter(pc.equal(table[where[0]], where[1]))
            values += table[name].to_pylist()
        return values

    def done_ids(self) -> set[str]:
        """The run ids already written (ok or failed)."""
        return set(self._column("run_id"))

    def failed_ids(self) -> set[str]:
        return set(self._column("run_id", ("status", "failed")))

    def write(self, rows: list[dict]) -> Path:
        """Write one batch's rows as one file, atomically."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.dir.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist([{c: _plain(r.get(c)) for c in COLUMNS} for r in rows], schema=schema())
        target = self.dir / f"part-{digest(sorted(r['run_id'] for r in rows))}.parquet"
        fd, tmp = tempfile.mkstemp(prefix=".part-", suffix=".tmp", dir=self.dir)
        try:
            with os.fdopen(fd, "wb") as f:
                pq.write_table(table, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return target

    def drop_failed(self) -> int:
        """Rewrite the files that hold failed rows without them (to run those again); returns
        how many rows were dropped."""
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        dropped = 0
        for f in self.files():
            table = pq.read_table(f)
            keep = table.filter(pc.not_equal(table["status"], "failed"))
            if keep.num_rows == table.num_rows:
                continue
            dropped += table.num_rows - keep.num_rows
            f.unlink()             # first: if interrupted now, the kept runs are simply run again
            if keep.num_rows:
                self.write(keep.to_pylist())
        return dropped

    def table(self):
        import pyarrow as pa
        import pyarrow.parquet as pq

        files = self.files()
        if not files:
            return schema().empty_table()
        return pa.concat_tables([pq.read_table(f, schema=schema()) for f in files])

    def dataframe(self):
        """All rows as a pandas DataFrame."""
        return self.table().to_pandas()


def _plain(v):
    """numpy scalars to Python (pyarrow takes both, but be explicit about NaN-as-float)."""
    if hasattr(v, "item") and not isinstance(v, (list, dict, str)):
        return v.item()
    return v
