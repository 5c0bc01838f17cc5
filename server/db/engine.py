"""Engines and sessions for SQLite (WAL, foreign keys, immediate write transactions) and PostgreSQL."""

from __future__ import annotations

import os
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import orjson
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

SQLITE_BUSY_TIMEOUT_MS = 10_000


def _json_dumps(value: Any) -> str:
    return orjson.dumps(value).decode()


# orjson parses a 3,000-polygon label set five times faster than the standard library.
JSON_OPTIONS: dict[str, Any] = {"json_serializer": _json_dumps, "json_deserializer": orjson.loads}


class DatabaseBusy(Exception):
    """A writer waited longer than the busy timeout for the SQLite write lock (the API answers 503)."""


def _sqlite_engine(url: str, begin: str, lock: threading.Lock | None = None) -> Engine:
    engine = create_engine(
        url,
        connect_args={"check_same_thread": False, "timeout": SQLITE_BUSY_TIMEOUT_MS / 1000},
        pool_size=8,
        max_overflow=24,
        **JSON_OPTIONS,
    )

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: sqlite3.Connection, _record: Any) -> None:
        # Python's sqlite3 opens transactions itself and too late; let SQLAlchemy's "begin" event do it.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        # Writers of this process queue on a lock (FIFO-ish, no sleeping): SQLite's own busy handler polls with
        # growing sleeps, which turns 20 concurrent writers into second-long tails. The busy timeout stays as
        # the fallback against other processes.
        if lock is not None:
            if not lock.acquire(timeout=SQLITE_BUSY_TIMEOUT_MS / 1000):
                raise DatabaseBusy(
                    f"the database is busy: another writer held it for {SQLITE_BUSY_TIMEOUT_MS / 1000:.0f} s; try again"
                )
            connection.info["holds_write_lock"] = True
        # A write transaction takes SQLite's lock up front: a deferred one that reads then writes can fail
        # with SQLITE_BUSY at once (lock upgrade deadlock) instead of waiting for the busy timeout.
        try:
            connection.exec_driver_sql(begin)
        except BaseException:
            _release(connection)
            raise
        connection.info["wrote"] = False

    @event.listens_for(engine, "before_cursor_execute")
    def _on_execute(connection: Any, _cursor: Any, statement: str, *_args: Any) -> None:
        # Anything but a plain SELECT counts as a write (a CTE, a PRAGMA): ending such a transaction early is
        # for :meth:`Database.end_read_only` to refuse.
        if statement.lstrip()[:6].upper() != "SELECT":
            connection.info["wrote"] = True

    def _release(connection: Any) -> None:
        if lock is not None and connection.info.pop("holds_write_lock", False):
            lock.release()

    event.listen(engine, "commit", _release)
    event.listen(engine, "rollback", _release)
    return engine


class Database:
    """The engines of one database URL: ``read_session`` for reads, ``write_session`` for writes.

    On SQLite the two differ only in how they begin a transaction (``BEGIN`` / ``BEGIN IMMEDIATE``), so that
    concurrent writers queue on the busy timeout instead of failing; on PostgreSQL they share one engine.
    """

    def __init__(self, url: str) -> None:
        self.url = url
        parsed = make_url(url)
        self.is_sqlite = parsed.get_backend_name() == "sqlite"
        if self.is_sqlite:
            if parsed.database and parsed.database != ":memory:":
                Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
            self.read_engine = _sqlite_engine(url, "BEGIN")
            self.write_engine = _sqlite_engine(url, "BEGIN IMMEDIATE", threading.Lock())
        else:
            # application_name: pg_stat_activity tells which process (API worker, job worker) holds a connection
            self.read_engine = create_engine(
                url,
                pool_size=10,
                max_overflow=30,
                pool_pre_ping=True,
                connect_args={"application_name": f"textpnp:{os.getpid()}"},
                **JSON_OPTIONS,
            )
            self.write_engine = self.read_engine
        self._read = sessionmaker(self.read_engine, expire_on_commit=False)
        self._write = sessionmaker(self.write_engine, expire_on_commit=False)

    def end_read_only(self, session: Session) -> None:
        """Commit ``session``'s transaction if it has only read so far (SQLite: releases the write lock that a
        write session's reads after its last commit took); nothing otherwise. Called when a route returns, before
        its answer is serialised in another worker thread."""
        if not self.is_sqlite or not session.in_transaction() or session.new or session.dirty or session.deleted:
            return
        connection = session.connection()
        if connection.engine is self.write_engine and not connection.info.get("wrote", True):
            session.commit()

    def session(self, *, write: bool) -> Session:
        return (self._write if write else self._read)()

    @contextmanager
    def write_session(self) -> Iterator[Session]:
        """A session for embedded writers (CLI, synth, capture); rolled back if the block raises."""
        with self.session(write=True) as session:
            try:
                yield session
            except BaseException:
                session.rollback()
                raise

    @contextmanager
    def read_session(self) -> Iterator[Session]:
        with self.session(write=False) as session:
            yield session

    def dispose(self) -> None:
        self.read_engine.dispose()
        if self.write_engine is not self.read_engine:
            self.write_engine.dispose()
