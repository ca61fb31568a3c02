"""The write path's statements on the raw driver (service.db.direct) against SQLAlchemy's own execution
of the same statements, on SQLite and PostgreSQL; and the feature processes (service.feature_workers).

SQLAlchemy is the independent implementation here: a row written by a DirectStatement must read back
through SQLAlchemy exactly as if SQLAlchemy had written it, and the reverse."""

from __future__ import annotations

import functools
import os
import signal
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError

from models.exceptions import ModelInputError
from service.db import timelines
from service.db.direct import DirectStatement
from service.db.engine import create_engine
from service.db.repositories import create_asset
from service.db.session import session_factories
from service.db.tables import Asset, AssetState, CalibrationRecord, Reading
from service.feature_workers import FeatureProcesses
from service.features import window_features
from service.positions import Position, order_key

_readings = Reading.__table__


@pytest.fixture
def engine(migrated_database_url: str) -> Iterator[Engine]:
    engine = create_engine(migrated_database_url)
    with session_factories(engine).write() as session, session.begin():
        session.add(CalibrationRecord(name="c", calibration_id="0" * 64, artifact={}, builtin=False))
        session.flush()
        create_asset(session, asset_id="a", name="a", calibration="c")
    yield engine
    engine.dispose()


def reading(reading_id: str, moment: datetime, value: float | None) -> dict[str, Any]:
    return {
        "asset_id": "a",
        "reading_id": reading_id,
        "kind": "film",
        "measured_at": moment,
        "order_key": order_key(0, reading_id),
        "body_sha256": "f" * 64,
        "speed_m_s": None,
        "load_n": 12.5,
        "temperature_c": None,
        "value": value,
        "settings_version": None,
        "features": {"thickness_m": value, "nested": [1, 2.5, None]},
        "response": {"ok": True},
    }


T0 = datetime(2025, 6, 1, 12, 0, 0, 123456, tzinfo=UTC)


def test_a_reading_inserted_directly_reads_back_through_sqlalchemy_unchanged(engine: Engine) -> None:
    sessions = session_factories(engine)
    with sessions.write() as session, session.begin():
        [pk] = timelines.insert_readings(session, [reading("r1", T0, 9e-7)])
    with sessions.read() as session:
        row = session.get(Reading, pk)
        assert row is not None
        stored = (row.reading_id, row.kind, row.measured_at, row.value, row.load_n)
        assert stored == ("r1", "film", T0, 9e-7, 12.5)
        assert row.order_key == order_key(0, "r1")
        assert row.features == {"thickness_m": 9e-7, "nested": [1, 2.5, None]}
        assert row.response == {"ok": True}
        # received_at was left out, so the column's Python default (utc_now) filled it, as in SQLAlchemy.
        assert abs(row.received_at - datetime.now(UTC)) < timedelta(minutes=1)


def test_a_select_run_directly_gives_what_sqlalchemy_gives(engine: Engine) -> None:
    sessions = session_factories(engine)
    with sessions.write() as session, session.begin():
        later = T0 + timedelta(hours=1)
        session.execute(sa.insert(_readings), [reading("r1", T0, 9e-7), reading("r2", later, 8e-7)])
    statement = (
        sa.select(_readings.c.id, _readings.c.measured_at, _readings.c.order_key, _readings.c.features)
        .where(_readings.c.asset_id == sa.bindparam("asset_id"), _readings.c.kind == "film")
        .order_by(_readings.c.measured_at)
        .limit(5)
    )
    with sessions.read() as session:
        expected = [tuple(row) for row in session.execute(statement, {"asset_id": "a"})]
        got, _ = DirectStatement(statement).execute(session, {"asset_id": "a"})
    assert [tuple(row) for row in got] == expected
    assert len(got) == 2
    assert got[1].measured_at == T0 + timedelta(hours=1)  # named fields, zoned UTC
    # The union of the latest film and roughness readings, with its literal kinds and LIMIT 1.
    with sessions.read() as session:
        found = timelines.latest_contexts_at(
            session, asset_id="a", at_or_before=Position(T0 + timedelta(hours=2), order_key(9, "x"))
        )
    assert set(found) == {"film"}
    assert found["film"].value == 8e-7


def test_the_state_row_round_trips_through_the_direct_update_and_select(engine: Engine) -> None:
    sessions = session_factories(engine)
    head = Position(T0, order_key(2, "w1"))
    state = {"weights": [0.25, 0.5, 0.25], "n": 3, "nested": {"a": None}}
    with sessions.write() as session, session.begin():
        timelines.save_timeline(
            session, asset_id="a", state=state, last_sequence=7, head=head, current_stage="normal_wear"
        )
        locked = timelines.lock_timeline(session, asset_id="a")
    assert (locked.state, locked.last_sequence, locked.head, locked.current_stage) == (
        state,
        7,
        head,
        "normal_wear",
    )
    with sessions.read() as session:
        row = session.get(AssetState, "a")
        assert row is not None
        assert (row.state, row.head_measured_at) == (state, T0)
        asset = session.get(Asset, "a")
        assert asset is not None
        assert locked.config.calibration == asset.calibration == "c"


def test_a_duplicate_raises_sqlalchemys_integrity_error_and_the_session_goes_on(engine: Engine) -> None:
    sessions = session_factories(engine)
    with sessions.write() as session, session.begin():
        timelines.insert_readings(session, [reading("r1", T0, 1e-6)])
        with pytest.raises(IntegrityError), session.begin_nested():
            timelines.insert_readings(session, [reading("r1", T0, 2e-6)])
        # The savepoint was rolled back alone: the transaction still works, through either path.
        timelines.insert_readings(session, [reading("r2", T0, 3e-6)])
        # A unit that wrote directly and then failed leaves nothing: its statements ran inside its
        # SAVEPOINT (the connection is asked anew in each nested transaction, which emits it).
        with pytest.raises(RuntimeError, match="fails after"):
            _failing_unit(session)
        timelines.insert_readings(session, [reading("r4", T0, 5e-6)])
    with sessions.read() as session:
        values = session.scalars(sa.select(Reading.value).order_by(Reading.reading_id)).all()
    assert values == [1e-6, 3e-6, 5e-6]


def _failing_unit(session: Any) -> None:
    with session.begin_nested():
        timelines.insert_readings(session, [reading("r3", T0, 4e-6)])
        raise RuntimeError("the unit fails after its insert")


def test_feature_processes_compute_raise_and_survive_a_crash(make_window: Any) -> None:
    window = make_window().astype(np.float32)
    processes = FeatureProcesses(1)
    try:
        task = functools.partial(window_features, window, 25600.0, "m/s2")
        assert processes.run(task).features == task().features
        with pytest.raises(ModelInputError):  # the computation's own error comes back as itself
            processes.run(functools.partial(window_features, window[:10], 25600.0, "m/s2"))
        [pid] = processes.pids()
        # A process that dies mid-computation (the task kills it): the task runs again in this
        # thread, where that process is gone by then, so the answer here is ProcessLookupError.
        with pytest.raises(ProcessLookupError):
            processes.run(functools.partial(os.kill, pid, signal.SIGKILL))
        [replacement] = processes.pids()
        assert replacement != pid
        assert processes.run(task).features == task().features
        os.kill(replacement, signal.SIGKILL)  # killed while idle: the next computation still succeeds
        assert processes.run(task).features == task().features
    finally:
        processes.close()
    assert processes.pids() == []


def test_feature_processes_keep_working_after_tasks_and_answers_that_do_not_pickle() -> None:
    """Tasks are module-level callables the feature process can import (these tests are not a
    package, so their own functions cannot be sent)."""
    processes = FeatureProcesses(1)
    try:
        processes.run(functools.partial(str, 0))
        [pid] = processes.pids()
        with pytest.raises(RuntimeError, match="could not be pickled"):
            processes.run(lambda: 1)  # a lambda does not pickle: nothing is sent
        with pytest.raises(RuntimeError, match="could not send its answer"):
            processes.run(functools.partial(eval, "lambda: None"))  # its result does not pickle
        with pytest.raises(ZeroDivisionError):
            processes.run(functools.partial(eval, "1 / 0"))  # the task's own error comes back as itself
        assert processes.run(functools.partial(str, 42)) == "42"
        assert processes.pids() == [pid]  # the same process throughout
    finally:
        processes.close()


def test_closing_feature_processes_while_one_computes_loses_no_answer() -> None:
    import threading
    import time

    processes = FeatureProcesses(1)
    processes.run(functools.partial(str, 0))  # started
    answers: list[Any] = []

    def compute() -> None:
        answers.append(processes.run(functools.partial(time.sleep, 1.0)))

    worker = threading.Thread(target=compute)
    worker.start()
    threading.Event().wait(0.3)  # it is computing in the feature process
    processes.close()
    worker.join(10)
    assert answers == [None]  # time.sleep's answer, computed in the feature process
    assert processes.pids() == []  # its holder stopped it once it had answered
    assert processes.run(functools.partial(str, 7)) == "7"  # after close: computed in this thread


def test_json_none_and_python_defaults_match_sqlalchemy(engine: Engine) -> None:
    """None in a JSON column is JSON null (not SQL NULL, which the column refuses), as SQLAlchemy
    writes it; columns left out get their Python defaults."""
    sessions = session_factories(engine)
    row = reading("r1", T0, None)
    row["features"] = None
    with sessions.write() as session, session.begin():
        [pk] = timelines.insert_readings(session, [row])
        session.execute(sa.insert(_readings), [{**row, "reading_id": "r2", "order_key": order_key(0, "r2")}])
    with engine.connect() as connection:
        stored = connection.execute(
            sa.text("SELECT reading_id, features IS NULL FROM readings ORDER BY reading_id")
        ).all()
    assert [tuple(r) for r in stored] == [("r1", False), ("r2", False)]  # both JSON null, neither SQL NULL
    with sessions.read() as session:
        got = session.get(Reading, pk)
        assert got is not None
        assert got.features is None


def test_a_session_whose_flush_failed_refuses_direct_statements_as_sqlalchemy_does(engine: Engine) -> None:
    from sqlalchemy.exc import PendingRollbackError

    sessions = session_factories(engine)
    with sessions.write() as session:
        session.begin()
        timelines.lock_timeline(session, asset_id="a")  # remembers the connection
        session.add(CalibrationRecord(name="c", calibration_id="1" * 64, artifact={}, builtin=False))
        with pytest.raises(IntegrityError):
            session.flush()  # the name exists: the transaction is now unusable
        with pytest.raises(PendingRollbackError):
            timelines.lock_timeline(session, asset_id="a")
        session.rollback()
