"""Where export files live: rows of ``study_export_chunks`` (:data:`CHUNK_BYTES` each).

A file is copied in from a local temporary file in write transactions of at most
:data:`BATCH_CHUNKS` chunks (so SQLite's write lock is never held for the whole copy, which
live trials would feel), and the export row gets its SHA-256, size and chunk count in the
transaction of the last batch: an export is downloadable only once all of it is stored. A copy
that fails removes the chunks it wrote (:func:`discard`); chunks of an export that never became
ready are removed when the stalled-job sweep fails the job of a worker killed mid-copy
(:func:`gaitloop.exports.export_job.on_export_failed`), and by :func:`purge` once the export
expires in any case.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import BinaryIO

from sqlalchemy import delete, insert, select, update
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db.base import utcnow
from gaitloop.db.engine import read_only
from gaitloop.db.models import StudyExport, StudyExportChunk

__all__ = ["BATCH_CHUNKS", "CHUNK_BYTES", "TTL", "Stored", "discard", "iter_chunks", "purge",
           "store_file"]

CHUNK_BYTES = 1 << 20  # 1 MiB: one bytea/BLOB value per row, one read per streamed piece
BATCH_CHUNKS = 8  # chunks per write transaction (~8 MiB)
TTL = timedelta(days=7)  # an export is kept this long after it was written


@dataclass(frozen=True)
class Stored:
    sha256: str
    size_bytes: int
    n_chunks: int
    expires_at: datetime


def store_file(factory: sessionmaker[Session], export_id: int, source: BinaryIO,
               n_signals: int | None) -> Stored:
    """Copy ``source`` (read from its current position to the end) into the export's chunks and
    mark the export ready; on any error the chunks written so far are removed again."""
    digest = hashlib.sha256()
    seq = size = 0
    try:
        done = False
        while not done:
            with factory.begin() as session:
                for _ in range(BATCH_CHUNKS):
                    piece = source.read(CHUNK_BYTES)
                    if not piece:
                        done = True
                        break
                    digest.update(piece)
                    session.execute(insert(StudyExportChunk),
                                    [{"export_id": export_id, "seq": seq, "data": piece}])
                    seq += 1
                    size += len(piece)
                if done:
                    now = utcnow()
                    stored = Stored(digest.hexdigest(), size, seq, now + TTL)
                    hit = session.execute(
                        update(StudyExport).where(StudyExport.id == export_id).values(
                            sha256=stored.sha256, size_bytes=size, n_chunks=seq,
                            n_signals=n_signals, ready_at=now, expires_at=stored.expires_at))
                    if hit.rowcount != 1:  # type: ignore[attr-defined]
                        raise LookupError(f"export {export_id} no longer exists")
    except BaseException:
        discard(factory, export_id)
        raise
    return stored


def discard(factory: sessionmaker[Session], export_id: int) -> None:
    """Remove every chunk of an export; its row stays, without a checksum: not downloadable
    (also when its file had been stored completely but its job then failed)."""
    with factory.begin() as session:
        session.execute(delete(StudyExportChunk).where(StudyExportChunk.export_id == export_id))
        session.execute(update(StudyExport).where(StudyExport.id == export_id).values(
            sha256=None, size_bytes=None, n_chunks=0, ready_at=None))


def iter_chunks(factory: sessionmaker[Session], export_id: int, n_chunks: int) -> Iterator[bytes]:
    """The file's bytes, one chunk per short read (no transaction stays open between pieces,
    however slowly the client reads)."""
    for seq in range(n_chunks):
        with read_only(factory) as session:
            piece = session.scalar(select(StudyExportChunk.data).where(
                StudyExportChunk.export_id == export_id, StudyExportChunk.seq == seq))
        if piece is None:
            raise LookupError(f"export {export_id} lost chunk {seq} (expired and removed?)")
        yield piece


def purge(factory: sessionmaker[Session], now: datetime | None = None) -> int:
    """Delete exports past their expiry (ready ones :data:`TTL` after writing, unfinished ones
    :data:`TTL` after the request) with their chunks; returns how many."""
    now = now or utcnow()
    with factory.begin() as session:
        ids = list(session.scalars(select(StudyExport.id).where(StudyExport.expires_at < now)))
        if ids:
            session.execute(delete(StudyExportChunk).where(StudyExportChunk.export_id.in_(ids)))
            session.execute(delete(StudyExport).where(StudyExport.id.in_(ids)))
    return len(ids)
