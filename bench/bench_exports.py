"""Wall time and peak memory of the study export with signals: in-request vs export job.

    .venv/bin/python bench/bench_exports.py --database sqlite:////tmp/demo.db --mode request
    .venv/bin/python bench/bench_exports.py --database ... --mode job

One measurement per process (peak RSS is the process's high-water mark, ``ru_maxrss``); prints
one JSON line: mode, seconds (wall), cpu_seconds (this process), peak_rss_mib, rss_before_mib,
size_bytes, n_signals; for a job also job_seconds, job_cpu_seconds and download_seconds (reading
every stored chunk back, checksum checked).
"""

from __future__ import annotations

import argparse
import json
import resource
import time


def _rss_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--database", required=True)
    ap.add_argument("--mode", choices=["request", "job"], required=True)
    args = ap.parse_args()

    from gaitloop.db.engine import make_engine, make_session_factory, read_only
    from gaitloop.exports import study_export as exports
    from gaitloop.exports.study_tables import StudyFilter

    engine = make_engine(args.database)
    factory = make_session_factory(engine)
    with factory() as s:  # warm: imports, connection, schema
        s.execute(__import__("sqlalchemy").text("SELECT 1"))
    before = _rss_mib()
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    if args.mode == "request":
        with read_only(factory) as db:
            tables = exports.collect(db, StudyFilter())
            data = exports.to_zip_bytes(db, tables, signals=True)
        out = {"size_bytes": len(data), "n_signals": len(tables.recordings)}
    else:
        from gaitloop.db.models import Job, StudyExport
        from gaitloop.exports.export_job import create_export
        from gaitloop.runtime import jobs

        class _NoRunner:
            def submit(self, job_id: int) -> None: ...
            def close(self) -> None: ...

        with factory.begin() as db:
            job = create_export(db, _NoRunner(), None, "zip", True, StudyFilter())
            job_id = job.id
        status = jobs.execute(factory, job_id)
        with factory() as db:
            job = db.get(Job, job_id)
            exp = db.get(StudyExport, job.result["export_id"]) if job.result else None
            out = {"status": status, "error": job.error,
                   "size_bytes": exp.size_bytes if exp else None,
                   "n_signals": exp.n_signals if exp else None}
        job_seconds = time.perf_counter() - t0
        out["job_cpu_seconds"] = round(time.process_time() - cpu0, 2)
        if exp is not None:  # what the download route streams: every chunk, checksum checked
            import hashlib

            from gaitloop.exports.export_store import iter_chunks

            t1 = time.perf_counter()
            digest = hashlib.sha256()
            for piece in iter_chunks(factory, exp.id, exp.n_chunks):
                digest.update(piece)
            assert digest.hexdigest() == exp.sha256
            out["download_seconds"] = round(time.perf_counter() - t1, 2)
        out["job_seconds"] = round(job_seconds, 2)
    seconds = time.perf_counter() - t0
    out.setdefault("cpu_seconds", round(time.process_time() - cpu0, 2))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"mode": args.mode, "seconds": round(seconds, 2),
                      "peak_rss_mib": round(peak, 1), "rss_before_mib": round(before, 1),
                      **out}))
    engine.dispose()


if __name__ == "__main__":
    main()
