"""Service benchmarks, measured side by side in one run on this machine.

1. Recommendation latency: from the device chunk that completes a measurement (sent through
   ``POST /devices/{trial}/samples`` in half-second chunks, paced at ``--speedup`` × real time)
   to the ``recommendation`` event at a connected SSE client,
   p50/p99 with 1 and with 50 concurrent live trials — next to the same path for an event that
   needs no measurement (``response_logged`` after ``POST …/response``), the bare cost of the
   bus + SSE. Target: p99 ≤ 100 ms at 50 trials.
2. Rating submissions per second through ``POST /conditions/{id}/ratings`` (auth, CSRF,
   validation, blinding, audit) against a bare endpoint doing the same INSERT, same server
   process, same database. Target: ≥ 0.5 × the bare rate.

Run:  .venv/bin/python bench/bench_service.py [--trials 50] [--rounds 3] [--ratings 1200]
          [--speedup S] [--database-url URL] [--workers N] [--clients P] [--parts single,many,ratings]

The load generator runs in ``--clients`` processes of its own (not the server's), sends
pre-encoded sample chunks and scans the SSE lines without decoding plot payloads; each latency
is still taken at the client, from just before the completing chunk is sent to the end of the
``recommendation`` event on that trial's open SSE connection.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
API = "/api/v1"
PASSWORD = "bench-password-123"


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(tmp: Path, database_url: str | None,
                 workers: int = 1) -> tuple[list[subprocess.Popen], list[str], dict]:
    """Set up a fresh database and start ``workers`` app processes on it, each on its own port
    (as behind a load balancer with sticky routing per trial; several need PostgreSQL)."""
    env = {**os.environ, "GAITLOOP_DATABASE_URL": database_url or f"sqlite:///{tmp / 'bench.db'}",
           "GAITLOOP_DEMO": "1", "GAITLOOP_DEMO_PASSWORD": PASSWORD,
           "GAITLOOP_DATA_DIR": str(tmp / "data"),
           "GAITLOOP_VIEWER_ENABLED": "0", "GAITLOOP_LOG_LEVEL": "warning",
           "GAITLOOP_BENCH_BARE_ROUTE": "1"}
    exe = [sys.executable, "-m", "gaitloop"]
    for step in (["db", "upgrade"], ["demo", "setup", "--no-seed-study"],
                 ["demo", "seed", "--subjects", "1", "--json"]):
        subprocess.run(exe + step, env=env, check=True, capture_output=True)
    procs, urls = [], []
    for _ in range(workers):
        port = free_port()
        # the bare endpoint lives in a tiny app factory defined below
        procs.append(subprocess.Popen([sys.executable, str(Path(__file__)), "--serve", str(port)],
                                      env={**env, "GAITLOOP_PORT": str(port)}))
        urls.append(f"http://127.0.0.1:{port}")
    for url in urls:
        for _ in range(300):
            try:
                if httpx.get(url + f"{API}/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        else:
            raise RuntimeError("server did not start")
    return procs, urls, env


def serve(port: int) -> None:
    """The real app plus one bare route: INSERT a rating, nothing else."""
    import uvicorn
    from sqlalchemy import text

    from gaitloop.api.app import create_app

    app = create_app()

    @app.post("/bare/ratings")
    def bare(body: dict) -> dict:  # type: ignore[type-arg]
        with app.state.session_factory.begin() as s:
            s.execute(text("INSERT INTO ratings (condition_id, rater_id, phase, value, version, "
                           "created_at, updated_at) VALUES (:c, :r, :p, :v, 1, CURRENT_TIMESTAMP, "
                           "CURRENT_TIMESTAMP)"), body)
        return {"ok": True}

    # the bare route must win over the static mount at "/"
    app.router.routes.insert(0, app.router.routes.pop())
    uvicorn.run(app, host="127.0.0.1", port=port, log_level="warning")


async def login(client: httpx.AsyncClient, username: str) -> None:
    res = await client.post(f"{API}/auth/login", json={"username": username, "password": PASSWORD})
    res.raise_for_status()
    client.headers["X-CSRF-Token"] = res.json()["csrf_token"]


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.array(values), q)) if values else float("nan")


# --- 1. latency ---------------------------------------------------------------------------------
def chunks_for(fs: float, seconds: float, chunk: int) -> list[dict]:
    """Plausible robot signals (a walking sawtooth and smooth joint curves), in chunks."""
    from gaitloop.core.signals import REQUIRED_CHANNELS

    n = int(seconds * fs)
    t = np.arange(n) / fs
    gi = (t * 0.55 * 100) % 100
    phase = 2 * np.pi * gi / 100
    chans = {"gait_index": gi}
    for name in REQUIRED_CHANNELS[1:]:
        base = 0.4 * np.sin(phase) if "angle" in name else 10 * np.cos(phase)
        chans[name] = base + 0.01 * np.sin(7 * phase)
    return [{k: v[i:i + chunk].round(5).tolist() for k, v in chans.items()}
            for i in range(0, n, chunk)]


def encoded_chunks(fs: float, seconds: float, chunk: int) -> list[bytes]:
    """The request bodies of :func:`chunks_for`, JSON-encoded once (the load generator must not
    spend its CPU re-encoding the same samples 100 times a second)."""
    return [json.dumps({"sample_rate": fs, "channels": c}, separators=(",", ":")).encode()
            for c in chunks_for(fs, seconds, chunk)]


async def one_trial(urls: list[str], k: int, token: str, clin_cookies: dict, csrf: str,
                    subject_id: int, rounds: int, chunks: list[bytes], out: dict,
                    pace_s: float, delay_s: float = 0.0) -> None:
    """Trial ``k``: its device sticks to app process ``k mod P``, its clinician (SSE client and
    requests) uses the next one, so with several processes every event crosses processes."""
    json_type = {"Content-Type": "application/json"}
    await asyncio.sleep(delay_s)  # --stagger: trials start spread out instead of all at once
    async with httpx.AsyncClient(base_url=urls[(k + 1) % len(urls)], timeout=120,
                                 cookies=clin_cookies, headers={"X-CSRF-Token": csrf}) as clin:
        settings = {"hip_rom": 41, "hip_offset": 3, "knee_rom": 56, "knee_offset": 3,
                    "speed": 2.0, "orthosis_speed": 0.55, "bws": 25}
        trial = (await clin.post(f"{API}/trials", json={
            "subject_id": subject_id, "device": "external", "initial_settings": settings})).json()
    # the device's process follows the trial id (any trial may be created on any process)
    dev_url = urls[trial["id"] % len(urls)]
    clin_url = urls[(trial["id"] + 1) % len(urls)]
    async with httpx.AsyncClient(base_url=clin_url, timeout=120, cookies=clin_cookies,
                                 headers={"X-CSRF-Token": csrf}) as clin, \
            httpx.AsyncClient(base_url=dev_url, timeout=120,
                              headers={"Authorization": f"Bearer {token}", **json_type}) as dev:
        tid = trial["id"]
        arrived: dict[bytes, asyncio.Future] = {}
        connected = asyncio.get_running_loop().create_future()

        async def listen() -> None:
            # Scan the stream's lines; an event counts as arrived at the blank line that ends it.
            # Payloads (25 Hz plot data) are never decoded: the client's CPU is the server's too.
            async with clin.stream("GET", f"{API}/trials/{tid}/events") as res:
                kind, buf = None, b""
                async for data in res.aiter_raw():
                    buf += data
                    *lines, buf = buf.split(b"\n")
                    for line in lines:
                        line = line.rstrip(b"\r")
                        if line.startswith(b"event:"):
                            kind = line[6:].strip()
                        elif line == b"" and kind:
                            if kind == b"state" and not connected.done():
                                connected.set_result(None)
                            fut = arrived.get(kind)
                            if fut is not None and not fut.done():
                                fut.set_result(time.perf_counter())
                            kind = None

        listener = asyncio.create_task(listen())
        await asyncio.wait_for(connected, 60)
        for step in range(rounds):
            for c in chunks[:-1]:
                t_next = time.perf_counter() + pace_s
                (await dev.post(f"{API}/devices/{tid}/samples", content=c)).raise_for_status()
                await asyncio.sleep(max(0.0, t_next - time.perf_counter()))
            loop = asyncio.get_running_loop()
            arrived[b"recommendation"] = loop.create_future()
            arrived[b"stop"] = arrived[b"recommendation"]
            t0 = time.perf_counter()
            out["sent"].append((step, time.time()))
            (await dev.post(f"{API}/devices/{tid}/samples", content=chunks[-1])).raise_for_status()
            t1 = await asyncio.wait_for(arrived[b"recommendation"], 60)
            out["measure"].append(t1 - t0)
            arrived[b"response_logged"] = loop.create_future()
            t0 = time.perf_counter()
            await clin.post(f"{API}/trials/{tid}/steps/{step}/response",
                            json={"answer": "agree", "client_id": f"b{tid}-{step}"})
            out["bare_event"].append(await asyncio.wait_for(arrived[b"response_logged"], 60) - t0)
            state = (await clin.get(f"{API}/trials/{tid}")).json()
            rec = state["steps"][-1]["recommendation"]
            change = {"hip_rom": 44} if rec["stop"] or not rec["setting"] else None
            applied = (await clin.post(f"{API}/trials/{tid}/steps/{step}/apply",
                                       json={"settings": change} if change else {})).json()
            await dev.post(f"{API}/devices/{tid}/settings",
                           json={"settings": applied["current_settings"]})
        listener.cancel()
        await clin.post(f"{API}/trials/{tid}/finish")


def _client_process(args: tuple) -> dict[str, list[float]]:
    """One load-generator process: ``n`` trials on one asyncio loop."""
    urls, token, cookies, csrf, n, rounds, pace_s, first, step, gap_s = args
    chunk_s = 0.5
    chunks = encoded_chunks(200.0, 45.0, int(200 * chunk_s))
    out: dict[str, list] = {"measure": [], "bare_event": [], "sent": []}

    async def run() -> None:
        await asyncio.gather(*(one_trial(urls, k, token, cookies, csrf, 1, rounds, chunks, out,
                                         pace_s, (first + k * step) * gap_s) for k in range(n)))

    asyncio.run(run())
    return out


async def _credentials(url: str, n_trials: int) -> tuple[str, dict, str]:
    async with httpx.AsyncClient(base_url=url, timeout=60) as admin:
        await login(admin, "admin")
        token = (await admin.post(f"{API}/service-tokens", json={"name": f"bench{n_trials}"}
                                  )).json()["token"]
    async with httpx.AsyncClient(base_url=url, timeout=60) as clin:
        await login(clin, "clinician")
        return token, dict(clin.cookies), clin.headers["X-CSRF-Token"]


def latency(urls: list[str], n_trials: int, rounds: int, speedup: float, processes: int,
            stagger_s: float = 0.0) -> dict:
    """``n_trials`` live trials driven from ``processes`` load-generator processes (each its own
    interpreter: the generator's parsing must not queue behind the server's work or itself)."""
    from concurrent.futures import ProcessPoolExecutor

    token, cookies, csrf = asyncio.run(_credentials(urls[0], n_trials))
    chunk_s = 0.5  # a robot adapter sends half a second of samples per request
    processes = max(1, min(processes, n_trials))
    shares = [n_trials // processes + (i < n_trials % processes) for i in range(processes)]
    with ProcessPoolExecutor(processes) as pool:
        gap_s = stagger_s / n_trials  # trial g starts g × gap_s after the first
        parts = list(pool.map(_client_process, [(urls, token, cookies, csrf, k, rounds,
                                                 chunk_s / speedup, i, processes, gap_s)
                                                for i, k in enumerate(shares)]))
    out = {k: [v for p in parts for v in p[k]] for k in ("measure", "bare_event")}
    result = {k: {"p50_ms": 1000 * pct(v, 50), "p99_ms": 1000 * pct(v, 99),
                  "max_ms": 1000 * max(v), "n": len(v)} for k, v in out.items()}
    # how close together the measurements completed: per round, the span of the completing
    # chunks' send times and the 10–90 % range of them (all trials' clocks are this machine's)
    sent: dict[int, list[float]] = {}
    for p in parts:
        for step, at in p["sent"]:
            sent.setdefault(step, []).append(at)
    result["completions_window_s"] = [
        {"all": round(max(v) - min(v), 3), "p10_p90": round(pct(v, 90) - pct(v, 10), 3)}
        for _, v in sorted(sent.items())]
    return result


# --- 2. rating throughput -------------------------------------------------------------------
def make_conditions(env: dict, n: int) -> list[int]:
    from sqlalchemy import create_engine, text

    eng = create_engine(env["GAITLOOP_DATABASE_URL"])
    with eng.begin() as c:
        subj = c.execute(text("SELECT id FROM subjects LIMIT 1")).scalar()
        sess = c.execute(text("INSERT INTO sessions (subject_id, kind, status, fixed_settings, "
                              "hardware_notes, source, started_at) VALUES (:s, 'data_collection',"
                              " 'open', '{}', '', 'clinic', CURRENT_TIMESTAMP) RETURNING id"),
                         {"s": subj}).scalar()
        ids = []
        for i in range(n):
            ids.append(c.execute(text(
                "INSERT INTO conditions (session_id, \"index\", settings, label, created_at) "
                "VALUES (:s, :i, '{}', 'bench', CURRENT_TIMESTAMP) RETURNING id"),
                {"s": sess, "i": i}).scalar())
        rater = c.execute(text("SELECT id FROM users WHERE username = 'therapist'")).scalar()
    eng.dispose()
    return ids, rater


async def ratings_rate(urls: list[str], env: dict, n_posts: int, concurrency: int = 8) -> dict:
    """Both routes through the same clients; with several app processes the 8 clients spread
    over them alike for both."""
    ids, rater = make_conditions(env, 2 * n_posts // 4 + 8)
    phases = ["HS", "MS", "TO", "MSW"]
    real_jobs = [(ids[i // 4], phases[i % 4]) for i in range(n_posts)]
    bare_jobs = [(ids[n_posts // 4 + 4 + i // 4], phases[i % 4]) for i in range(n_posts)]

    clients = [httpx.AsyncClient(base_url=urls[i % len(urls)], timeout=60)
               for i in range(concurrency)]

    async def run(jobs, post) -> float:
        queue = list(jobs)
        t0 = time.perf_counter()

        async def worker(client: httpx.AsyncClient):
            while queue:
                cid, ph = queue.pop()
                res = await post(client, cid, ph)
                assert res.status_code in (200, 201), res.text

        await asyncio.gather(*(worker(c) for c in clients))
        return len(jobs) / (time.perf_counter() - t0)

    try:
        for c in clients:
            await login(c, "therapist")
        real = await run(real_jobs, lambda t, c, p: t.post(f"{API}/conditions/{c}/ratings",
                                                           json={"phase": p, "value": 2}))
        bare = await run(bare_jobs, lambda t, c, p: t.post(
            "/bare/ratings", json={"c": c, "r": rater, "p": p, "v": 2}))
    finally:
        for c in clients:
            await c.aclose()
    return {"api_per_s": real, "bare_per_s": bare, "ratio": real / bare}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--serve", type=int)
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=10.0,
                    help="devices send their samples this many times faster than real time")
    ap.add_argument("--ratings", type=int, default=1200)
    ap.add_argument("--clients", type=int, default=2,
                    help="load-generator processes for the many-trial run")
    ap.add_argument("--stagger", type=float, default=0.0,
                    help="start the many trials spread evenly over this many seconds (0: all "
                         "at once, so their measurements complete within about a second)")
    ap.add_argument("--parts", default="single,many,ratings",
                    help="comma-separated subset of single, many, ratings")
    ap.add_argument("--workers", type=int, default=1,
                    help="app processes (each its own port; more than one needs PostgreSQL)")
    ap.add_argument("--database-url", default=None,
                    help="an EMPTY database to use (e.g. PostgreSQL); default: a fresh SQLite file")
    args = ap.parse_args()
    if args.serve:
        serve(args.serve)
        return
    with tempfile.TemporaryDirectory() as d:
        procs, urls, env = start_server(Path(d), args.database_url, args.workers)
        try:
            parts = set(args.parts.split(","))
            result = {
                "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                            "load_before": os.getloadavg()},
                "database": env["GAITLOOP_DATABASE_URL"].split(":")[0],
                "server_workers": args.workers,
                "device_speedup": args.speedup,
                "stagger_s": args.stagger,
            }
            if "single" in parts:
                result["latency_1"] = latency(urls, 1, max(args.rounds, 5), args.speedup, 1)
            if "many" in parts:
                result[f"latency_{args.trials}"] = latency(urls, args.trials, args.rounds,
                                                           args.speedup, args.clients,
                                                           args.stagger)
            if "ratings" in parts:
                result["ratings"] = asyncio.run(ratings_rate(urls, env, args.ratings))
            result["machine"]["load_after"] = os.getloadavg()
        finally:
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.wait(10)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
