"""Soak test: a real ``lubmon serve`` under a constant open-loop load for ten minutes or more.

Run (SQLite in a fresh temporary file, 1 worker, 10 minutes at 70 % of the measured capacity):

    .venv/bin/python benchmarks/soak.py

or against a PostgreSQL database of your own (it is migrated; asset ids carry a per-run prefix, so an
earlier run's assets do not collide):

    createdb -h 127.0.0.1 -U postgres lubmon_soak
    .venv/bin/python benchmarks/soak.py --database-url postgresql+psycopg://postgres@127.0.0.1:5432/lubmon_soak

What it does:

1. starts ``lubmon serve`` on a free port (a subprocess; ``--workers``, ``--feature-processes``) on a
   migrated database, and creates assets over HTTP;
2. measures the capacity with a short closed-loop ramp: at each concurrency of ``--ramp`` that many
   keep-alive clients, each a plant gateway that owns two assets, send the mix below back to back for
   ``--ramp-step`` seconds; the capacity is the highest throughput of the ramp [requests/s];
3. runs an open-loop load at ``--fraction`` of that capacity for ``--duration`` seconds from
   ``--client-processes`` separate processes (``--clients`` gateways in all, each sending at a constant
   rate on its own schedule, whatever the answers' latency): every request's status and times are
   recorded, and the server's resident memory (RSS summed over the server's process tree, from /proc)
   is sampled every ``--rss-every`` seconds.

The mix of one gateway's cycle of 40 requests: 24 binary vibration windows (25,600 float32 samples at
25.6 kHz, simulated with lubmon's own contact-dynamics model, ``models.dynamics``: the base-excited
oscillator of the paper's eq. (18) with the stiffness, damping and profile that the asset's state
gives), 4 film readings, 1 roughness profile (4,000 heights), 5 indicator readings (on the gateway's
second asset), 3 ``/stage``, 2 ``/history`` (the last two minutes) and 1 ``/spectrum``. Each asset
degrades along a life (film thickness falls from 2.7 to 0.9 um, the roughness grows from 0.55 to 4 um,
the asperities carry more of the load; the filter's prior dwell times are a third of a life each),
starting at a random point of it; at the end of a life the
gateway posts a ``part_replaced`` event and a new roughness and film reading, and the life begins again.
``measured_at`` is the time the gateway scheduled the request, so it increases for every asset.

Latency is counted from the scheduled send time (open loop: a request that waited because the client
fell behind counts that wait), and ``service`` time from the actual send. It prints a line per minute
(requests, errors by status class, p50 and p99) and a summary: requests, 5xx, other errors, p50/p99
overall and of the first and last minute, RSS at start and end, its maximum and slope [MiB per 10 min],
and the CPU the server, the clients and the rest of the machine used. It writes
``benchmarks/out/soak-<time>-<database>.json`` (summary, minutes, RSS samples, ramp), ``.npz`` (every
request), ``.png`` (latency percentiles, throughput and RSS over time) and the server log.

The exit status is 1 if any request got a 5xx or no answer, if the last minute's p99 exceeds
``--max-p99-ratio`` times the first's, or if the RSS slope over the second half exceeds
``--max-rss-slope``. The figures are measured on whatever machine runs this: on a small machine
shared with other work, the capacity and the latencies move with that other work; the JSON records the
load average and how much CPU the server, the clients and everything else used.
"""

from __future__ import annotations

import argparse
import http.client
import json
import math
import multiprocessing as mp
import os
import queue
import shutil
import sys
import tempfile
import threading
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from urllib.parse import quote, urlencode

import numpy as np
import orjson
from bench_ingest import Server, request, tree_cpu_s
from tqdm import tqdm

from models.dynamics.coupling import contact_excitation
from models.dynamics.oscillator import simulate_base_excitation
from models.features.vibration import vibration_features
from service.db import migrate
from service.settings import Settings, available_cpus, feature_processes_of

SAMPLE_RATE_HZ = 25_600.0
WINDOW_S = 1.0  # 25,600 samples
EXTERNAL_LOAD_N = 500.0
SPEED_M_S = 2.0
PROFILE_POINTS = 4000
PROFILE_SPACING_M = 1e-6
WORN_AT = 0.75  # fraction of a life after which the asset is fully worn
LEVELS = 16  # states along an asset's life with windows of their own
WINDOWS_PER_LEVEL = 2
CLIENT_TIMEOUT_S = 60.0
DRAIN_S = 60.0  # after the end, how long a client that fell behind may still send its backlog
OUT_DIR = Path(__file__).resolve().parent / "out"

KINDS = ("vibration", "film", "roughness", "indicators", "event", "stage", "history", "spectrum")
KIND_CODE = {kind: code for code, kind in enumerate(KINDS)}
#: Requests of one gateway's cycle, by kind; spread evenly over the cycle.
CYCLE_COUNTS = {
    "vibration": 24,
    "film": 4,
    "roughness": 1,
    "indicators": 5,
    "stage": 3,
    "history": 2,
    "spectrum": 1,
}
EXPECTED = {"POST": (201,), "GET": (200,)}


def operation_cycle() -> list[str]:
    """The kinds of one cycle, each kind's requests spread evenly (by their mid-point in the cycle)."""
    slots = [((k + 0.5) / n, kind) for kind, n in CYCLE_COUNTS.items() for k in range(n)]
    return [kind for _, kind in sorted(slots)]


# --- the simulated plant ---------------------------------------------------------------------------


def life_state(progress: float) -> dict[str, float]:
    """An asset's condition at ``progress`` in [0, 1] of its life: good lubrication to severe wear.

    Returns the film thickness [m], the wear surface roughness (RMS) [m], and the fractions of the
    load and of the nominal area carried by asperity contact [-] that set the contact dynamics.
    """
    p = min(max(progress / WORN_AT, 0.0), 1.0)  # the last part of a life is spent fully worn
    return {
        "film_m": 2.7e-6 - 1.8e-6 * p**2,
        "wsr_m": 0.55e-6 + 3.45e-6 * p**3,
        "load_ratio": 0.02 + 0.78 * p**2,
        "area_ratio": 0.01 + 0.79 * p**2,
    }


@dataclass
class Bank:
    """Pre-simulated vibration windows and their features, ``WINDOWS_PER_LEVEL`` per life level."""

    windows: list[list[bytes]]
    indicators: list[list[dict[str, float]]]

    @classmethod
    def simulate(cls, seed: int) -> Bank:
        rng = np.random.default_rng(seed)
        windows: list[list[bytes]] = []
        indicators: list[list[dict[str, float]]] = []
        for level in range(LEVELS):
            state = life_state(level / (LEVELS - 1))
            excitation = contact_excitation(
                state["load_ratio"], state["area_ratio"], state["wsr_m"], EXTERNAL_LOAD_N
            )
            level_windows, level_indicators = [], []
            for _ in range(WINDOWS_PER_LEVEL):
                sim = simulate_base_excitation(
                    excitation.dynamics.oscillator,
                    excitation.profile,
                    rng=rng,
                    duration_s=WINDOW_S,
                    sample_rate_hz=SAMPLE_RATE_HZ,
                )
                samples = sim.acceleration_m_s2.astype("<f4")
                features = vibration_features(samples, SAMPLE_RATE_HZ)
                level_windows.append(samples.tobytes())
                level_indicators.append(
                    {
                        "oft_m": state["film_m"],
                        "wsr_m": state["wsr_m"],
                        "crf_hz": float(features.crf_hz),
                        "crfa": float(features.crfa),
                    }
                )
            windows.append(level_windows)
            indicators.append(level_indicators)
        return cls(windows, indicators)


def rfc3339(epoch_s: float) -> str:
    return datetime.fromtimestamp(epoch_s, UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")


@dataclass
class GatewaySpec:
    """One plant gateway: a vibration/film/roughness asset, an indicators asset, where its life starts."""

    sensor_asset: str
    indicator_asset: str
    phase: float  # where in its life the asset is at the start [-]
    life_s: float  # length of a life [s]
    origin: float  # monotonic time at which the life is at ``phase``
    seed: int


class Gateway:
    """Builds a gateway's requests in order; one thread drives it, so its assets' times increase."""

    def __init__(self, spec: GatewaySpec, bank: Bank, wall0: float, mono0: float, tag: str = "") -> None:
        self.spec = spec
        self.bank = bank
        self.wall0, self.mono0 = wall0, mono0
        self.tag = tag  # keeps the set-up's reading ids apart from the load's
        self.rng = np.random.default_rng(spec.seed)
        self.cycle = operation_cycle()
        self.position = int(self.rng.integers(len(self.cycle)))
        self.counter = 0
        self.lives = {
            asset: self._life(asset, spec.origin)[0] for asset in (spec.sensor_asset, spec.indicator_asset)
        }
        self.pending: list[str] = []  # readings owed after a part replacement
        self.acknowledged = Counter[str]()  # 201 observations per asset
        self.statuses = Counter[str]()  # assessment status/stage of the observations answered

    def _life(self, asset: str, t_mono: float) -> tuple[int, float]:
        shift = 0.37 if asset == self.spec.indicator_asset else 0.0
        age = self.spec.phase + shift + (t_mono - self.spec.origin) / self.spec.life_s
        return math.floor(age), age - math.floor(age)

    def _level(self, progress: float) -> int:
        return min(LEVELS - 1, round(progress * (LEVELS - 1)))

    def _reading_id(self, prefix: str) -> str:
        self.counter += 1
        return f"{self.tag}{prefix}{self.counter}"

    def next_request(self, t_mono: float) -> tuple[str, str, str, bytes, str]:
        """(kind, method, path, body, content type) of the next request, measured at ``t_mono``."""
        measured_at = rfc3339(self.wall0 + (t_mono - self.mono0))
        if self.pending:
            kind = self.pending.pop(0)
        else:
            kind = self.cycle[self.position % len(self.cycle)]
            self.position += 1
        asset = self.spec.indicator_asset if kind == "indicators" else self.spec.sensor_asset
        life, progress = self._life(asset, t_mono)
        if kind in ("vibration", "film", "roughness", "indicators") and life > self.lives[asset]:
            # End of a life: the part is replaced, then (sensor asset) measured again.
            self.lives[asset] = life
            if asset == self.spec.sensor_asset:
                self.pending = ["roughness", "film"]
            event = {
                "event_id": self._reading_id("e"),
                "occurred_at": measured_at,
                "action": "part_replaced",
                "note": "soak: end of life",
            }
            return "event", "POST", f"/v1/assets/{asset}/events", orjson.dumps(event), "application/json"
        state = life_state(progress)
        level = self._level(progress)
        variant = int(self.rng.integers(WINDOWS_PER_LEVEL))
        if kind == "vibration":
            query = urlencode(
                {
                    "sample_rate_hz": f"{SAMPLE_RATE_HZ:g}",
                    "dtype": "float32",
                    "measured_at": measured_at,
                    "reading_id": self._reading_id("v"),
                    "speed_m_s": SPEED_M_S,
                    "load_n": EXTERNAL_LOAD_N,
                    "temperature_c": round(55.0 + 10.0 * progress, 2),
                },
                quote_via=quote,
            )
            path = f"/v1/assets/{asset}/vibration?{query}"
            return kind, "POST", path, self.bank.windows[level][variant], "application/octet-stream"
        if kind == "film":
            body: dict[str, Any] = {
                "reading_id": self._reading_id("f"),
                "measured_at": measured_at,
                "thickness_m": state["film_m"] * (1.0 + 0.02 * float(self.rng.standard_normal())),
            }
        elif kind == "roughness":
            heights = state["wsr_m"] * self.rng.standard_normal(PROFILE_POINTS)
            body = {
                "reading_id": self._reading_id("r"),
                "measured_at": measured_at,
                "spacing_m": PROFILE_SPACING_M,
                "heights_m": heights.tolist(),
            }
        elif kind == "indicators":
            noise = 1.0 + 0.02 * self.rng.standard_normal(4)
            values = self.bank.indicators[level][variant]
            body = {
                "reading_id": self._reading_id("i"),
                "measured_at": measured_at,
                **{
                    name: float(value * scale)
                    for (name, value), scale in zip(values.items(), noise, strict=True)
                },
            }
        elif kind == "stage":
            return kind, "GET", f"/v1/assets/{asset}/stage", b"", ""
        elif kind == "history":
            target = self.spec.indicator_asset if self.counter % 2 else self.spec.sensor_asset
            since = quote(rfc3339(self.wall0 + (t_mono - self.mono0) - 120.0))
            return kind, "GET", f"/v1/assets/{target}/history?since={since}&limit=100", b"", ""
        else:  # spectrum
            return kind, "GET", f"/v1/assets/{asset}/spectrum", b"", ""
        return kind, "POST", f"/v1/assets/{asset}/{kind}", orjson.dumps(body), "application/json"

    def observe(self, kind: str, path: str, status: int, payload: bytes) -> None:
        """Count the acknowledged observations and the assessments' stages."""
        if status == 201 and kind in ("vibration", "indicators"):
            asset = path.split("/")[3]
            self.acknowledged[asset] += 1
            assessment = orjson.loads(payload).get("assessment") or {}
            label = assessment.get("stage") or assessment.get("status") or "none"
            self.statuses[label] += 1


# --- client processes ------------------------------------------------------------------------------


@dataclass
class ClientPlan:
    """What one client process runs: its gateways, closed or open loop, and when."""

    port: int
    gateways: list[GatewaySpec]
    mode: str  # "closed" (back to back) or "open" (constant rate per gateway)
    duration_s: float
    rate_per_gateway: float = 0.0  # requests/s, open loop
    offsets_s: list[float] = field(default_factory=list)  # first send of each gateway after the start
    bank_seed: int = 0
    tag: str = ""  # prefix of the reading ids, so that a phase reusing assets never repeats an id


def _gateway_thread(
    plan: ClientPlan,
    gateway: Gateway,
    index: int,
    start: float,
    records: queue.SimpleQueue[tuple[Any, ...]],
    transport_errors: Counter[str],
) -> int:
    """Drive one gateway until the plan ends; returns how many scheduled requests it could not send."""
    end = start + plan.duration_s
    connection: http.client.HTTPConnection | None = None
    interval = 1.0 / plan.rate_per_gateway if plan.mode == "open" else 0.0
    first = start + (plan.offsets_s[index] if plan.mode == "open" else 0.0)
    k = 0
    while True:
        if plan.mode == "open":
            scheduled = first + k * interval
            if scheduled >= end:
                return 0
            now = time.monotonic()
            if now < scheduled:
                time.sleep(scheduled - now)
            elif now > end + DRAIN_S:
                return math.ceil((end - scheduled) / interval)
        else:
            scheduled = time.monotonic()
            if scheduled >= end:
                return 0
        kind, method, path, body, content_type = gateway.next_request(scheduled)
        sent = time.monotonic()
        payload, status = b"", 0
        try:
            if connection is None:
                connection = http.client.HTTPConnection("127.0.0.1", plan.port, timeout=CLIENT_TIMEOUT_S)
            headers = {"content-type": content_type} if body else {}
            connection.request(method, path, body=body or None, headers=headers)
            response = connection.getresponse()
            payload, status = response.read(), response.status
            if response.will_close:
                connection.close()
                connection = None
        except (OSError, http.client.HTTPException) as exc:
            transport_errors[f"{type(exc).__name__}: {exc}"[:120]] += 1
            if connection is not None:
                connection.close()
            connection = None
        done = time.monotonic()
        if status in EXPECTED[method]:
            gateway.observe(kind, path, status, payload)
        elif status:  # an answer, but not the expected one (no answer is counted above)
            transport_errors[f"{status} {kind}: {payload[:160]!r}"] += 1
        records.put((index, KIND_CODE[kind], status, scheduled, sent, done))
        k += 1


def client_process(
    plan: ClientPlan,
    wall0: float,
    mono0: float,
    out: Any,  # multiprocessing queue to the parent
    start_value: Any,  # multiprocessing Value: the common start (monotonic) set by the parent
    go: Any,  # multiprocessing Event
) -> None:
    """A client process: simulate its windows, wait for the start, drive its gateways, report."""
    bank = Bank.simulate(plan.bank_seed)
    gateways = [Gateway(spec, bank, wall0, mono0, tag=plan.tag) for spec in plan.gateways]
    records: queue.SimpleQueue[tuple[Any, ...]] = queue.SimpleQueue()
    transport_errors: Counter[str] = Counter()
    unsent: list[int] = []
    out.put(("ready", os.getpid()))
    go.wait()
    start = start_value.value
    cpu = time.process_time()

    crashes: list[str] = []

    def run(i: int) -> None:
        try:
            unsent.append(_gateway_thread(plan, gateways[i], i, start, records, transport_errors))
        except Exception:  # a bug of this script: the parent stops the run
            crashes.append(traceback.format_exc())

    threads = [threading.Thread(target=run, args=(i,), daemon=True) for i in range(len(gateways))]
    for thread in threads:
        thread.start()
    while any(thread.is_alive() for thread in threads):
        time.sleep(0.5)
        batch = []
        while not records.empty():
            batch.append(records.get())
        if batch:
            out.put(("records", batch))
    batch = []
    while not records.empty():
        batch.append(records.get())
    if batch:
        out.put(("records", batch))
    acknowledged: Counter[str] = Counter()
    statuses: Counter[str] = Counter()
    for gateway in gateways:
        acknowledged.update(gateway.acknowledged)
        statuses.update(gateway.statuses)
    out.put(
        (
            "done",
            {
                "pid": os.getpid(),
                "cpu_s": time.process_time() - cpu,
                "unsent": sum(unsent),
                "errors": dict(transport_errors),
                "acknowledged": dict(acknowledged),
                "statuses": dict(statuses),
                "crashes": crashes,
            },
        )
    )


# --- the server's memory and CPU -------------------------------------------------------------------


def process_tree(root: int) -> list[int]:
    """The pid ``root`` and all its descendants (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(parent, []).append(int(entry.name))
    tree, todo = [], [root]
    while todo:
        pid = todo.pop()
        tree.append(pid)
        todo += children.get(pid, [])
    return tree


def tree_memory_mib(root: int) -> tuple[float, float, int]:
    """(RSS, PSS, processes) summed over the process tree [MiB]; PSS shares pages between forks."""
    rss_kib = pss_kib = 0
    count = 0
    for pid in process_tree(root):
        try:
            status = Path(f"/proc/{pid}/status").read_text()
            rollup = Path(f"/proc/{pid}/smaps_rollup").read_text()
        except OSError:
            continue
        count += 1
        rss_kib += next(int(line.split()[1]) for line in status.splitlines() if line.startswith("VmRSS:"))
        pss_kib += next(int(line.split()[1]) for line in rollup.splitlines() if line.startswith("Pss:"))
    return rss_kib / 1024, pss_kib / 1024, count


def machine_busy_s() -> float:
    """CPU time [s] all cores spent on anything but idle and iowait since boot (/proc/stat)."""
    fields = [int(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    idle = fields[3] + fields[4]
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


# --- running a phase -------------------------------------------------------------------------------


@dataclass
class PhaseResult:
    records: np.ndarray[Any, Any]  # columns: gateway, kind, status, scheduled, sent, done (s after start)
    start: float  # monotonic
    reports: list[dict[str, Any]]
    # Samples (s after start, RSS MiB, PSS MiB, server CPU s, machine busy CPU s), every few seconds.
    rss: list[tuple[float, float, float, float, float]]
    cpu: dict[str, float]  # cores used by the server, the clients and the rest of the machine


def run_phase(
    plans: list[ClientPlan],
    server: Server,
    wall0: float,
    mono0: float,
    *,
    rss_every_s: float,
    minute_lines: bool,
    progress: bool,
    label: str,
) -> PhaseResult:
    """Start one process per plan, start them together, collect records, RSS samples and reports."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    start_value = ctx.Value("d", 0.0)
    go = ctx.Event()
    processes = [
        ctx.Process(target=client_process, args=(plan, wall0, mono0, out, start_value, go), daemon=True)
        for plan in plans
    ]
    for process in processes:
        process.start()
    ready = 0
    while ready < len(processes):
        message = out.get(timeout=120)
        ready += message[0] == "ready"
    start = time.monotonic() + 0.5
    start_value.value = start
    go.set()
    cpu_server, cpu_machine, cpu_self = tree_cpu_s(server.process.pid), machine_busy_s(), time.process_time()
    duration = plans[0].duration_s
    rows: list[tuple[Any, ...]] = []
    reports: list[dict[str, Any]] = []
    rss: list[tuple[float, float, float, float, float]] = []
    next_rss = start
    printed_minutes = 0
    bar = tqdm(
        total=round(duration), desc=label, unit="s", disable=not progress, leave=False, mininterval=1.0
    )
    while len(reports) < len(processes):
        now = time.monotonic()
        if now >= next_rss:
            mem_rss, mem_pss, _ = tree_memory_mib(server.process.pid)
            rss.append((now - start, mem_rss, mem_pss, tree_cpu_s(server.process.pid), machine_busy_s()))
            next_rss += rss_every_s
        try:
            kind, payload = out.get(timeout=0.25)
        except queue.Empty:
            kind, payload = "", None
        if kind == "records":
            rows.extend(payload)
        elif kind == "done":
            if payload["crashes"]:
                raise RuntimeError("a client thread failed:\n" + payload["crashes"][0])
            reports.append(payload)
        elapsed = min(time.monotonic() - start, duration)
        if int(elapsed) > bar.n:
            done_rows = [r for r in rows[-2000:] if r[5] > time.monotonic() - 10.0]
            bar.set_postfix(
                req=len(rows),
                err=sum(1 for r in rows[-2000:] if r[2] not in (200, 201)),
                last10s=len(done_rows),
            )
            bar.update(int(elapsed) - bar.n)
        # A minute's line (requests scheduled in it) once they have come in (the clients flush every 0.5 s).
        while minute_lines and (time.monotonic() - start) >= 60.0 * (printed_minutes + 1) + 5.0:
            lo, hi = start + 60.0 * printed_minutes, start + 60.0 * (printed_minutes + 1)
            minute = np.array([r for r in rows if lo <= r[3] < hi], dtype=float).reshape(-1, 6)
            answered = sum(1 for r in rows if lo <= r[5] < hi)
            tqdm.write(minute_line(printed_minutes + 1, minute, answered, rss))
            printed_minutes += 1
    elapsed = time.monotonic() - start
    cpu_server = tree_cpu_s(server.process.pid) - cpu_server
    cpu_machine = machine_busy_s() - cpu_machine
    cpu_clients = sum(r["cpu_s"] for r in reports) + time.process_time() - cpu_self  # with this process
    bar.close()
    for process in processes:
        process.join(timeout=30)
    records = np.array(rows, dtype=float).reshape(-1, 6)
    records[:, 3:] -= start
    cpu = {
        "seconds": elapsed,
        "server_cores": cpu_server / elapsed,
        "clients_cores": cpu_clients / elapsed,
        "machine_busy_cores": cpu_machine / elapsed,
        "other_cores": (cpu_machine - cpu_server - cpu_clients) / elapsed,
    }
    return PhaseResult(records=records, start=start, reports=reports, rss=rss, cpu=cpu)


def percentiles_ms(latency_s: np.ndarray[Any, Any]) -> tuple[float, float]:
    if latency_s.size == 0:
        return math.nan, math.nan
    p50, p99 = np.percentile(latency_s, [50, 99])
    return float(p50) * 1e3, float(p99) * 1e3


def status_classes(status: np.ndarray[Any, Any]) -> dict[str, int]:
    return {
        "2xx": int(np.count_nonzero((status >= 200) & (status < 300))),
        "4xx": int(np.count_nonzero((status >= 400) & (status < 500))),
        "5xx": int(np.count_nonzero(status >= 500)),
        "no_answer": int(np.count_nonzero(status == 0)),
    }


def minute_line(minute: int, records: np.ndarray[Any, Any], answered: int, rss: list[Any]) -> str:
    """The line of one minute: the requests scheduled in it, and the server's CPU per answer in it."""
    latency = records[:, 5] - records[:, 3]
    p50, p99 = percentiles_ms(latency)
    classes = status_classes(records[:, 2])
    memory = [sample[1] for sample in rss if sample[0] <= 60.0 * minute]
    cpu = server_cpu(rss, 60.0 * (minute - 1), 60.0 * minute)
    per_answer = cpu[0] * 60e3 / answered if answered else math.nan
    return (
        f"minute {minute:3d}: {len(records):6d} requests ({len(records) / 60.0:5.1f}/s), "
        f"2xx {classes['2xx']}, 4xx {classes['4xx']}, 5xx {classes['5xx']}, no answer "
        f"{classes['no_answer']}; latency p50 {p50:6.1f} ms, p99 {p99:7.1f} ms; "
        f"RSS {memory[-1] if memory else math.nan:6.1f} MiB; server {cpu[0]:.2f} cores "
        f"({per_answer:.1f} ms CPU per answer), rest of the machine {cpu[1]:.2f}"
    )


# --- setting up ------------------------------------------------------------------------------------


def binary_request(port: int, path: str, body: bytes) -> tuple[int, bytes]:
    """A binary window on a new connection (set-up only; the load keeps its connections)."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=CLIENT_TIMEOUT_S)
    try:
        connection.request("POST", path, body=body, headers={"content-type": "application/octet-stream"})
        response = connection.getresponse()
        return response.status, response.read()
    finally:
        connection.close()


def create_gateways(
    server: Server, prefix: str, count: int, life_s: float, seed: int, wall0: float, mono0: float
) -> list[GatewaySpec]:
    """Create two assets per gateway; give each sensor asset a film, roughness and vibration reading."""
    rng = np.random.default_rng(seed)
    bank = Bank.simulate(seed)
    specs = []
    for g in range(count):
        spec = GatewaySpec(
            sensor_asset=f"{prefix}-g{g}-bearing",
            indicator_asset=f"{prefix}-g{g}-rig",
            phase=float(rng.uniform(0.0, 1.0)),
            life_s=life_s,
            origin=time.monotonic(),
            seed=int(rng.integers(2**31)),
        )
        for asset in (spec.sensor_asset, spec.indicator_asset):
            # The filter's prior dwell times scaled to the compressed life (a real one lasts months).
            dwell = [life_s / 3.0, life_s / 3.0]
            body = {"asset_id": asset, "name": f"soak {asset}", "mean_dwell_s": dwell}
            status, answer = request(server.port, "POST", "/v1/assets", json.dumps(body).encode())
            if status != 201:
                raise RuntimeError(f"creating {asset}: {status} {answer[:300]!r}")
        gateway = Gateway(spec, bank, wall0, mono0, tag="setup-")
        gateway.cycle = ["roughness", "film", "vibration"]
        gateway.position = 0
        moment = time.monotonic() - 1.0  # before any reading of the phase
        for k in range(3):
            kind, method, path, body_bytes, content_type = gateway.next_request(moment + k * 0.001)
            if content_type == "application/octet-stream":
                status, answer = binary_request(server.port, path, body_bytes)
            else:
                status, answer = request(server.port, method, path, body_bytes)
            if status != 201:
                raise RuntimeError(f"setting up {spec.sensor_asset} ({kind}): {status} {answer[:300]!r}")
        specs.append(spec)
    return specs


def split(items: list[Any], parts: int) -> list[list[Any]]:
    return [chunk for chunk in (items[i::parts] for i in range(parts)) if chunk]


# --- the report ------------------------------------------------------------------------------------


def server_cpu(samples: list[tuple[float, ...]], lo: float, hi: float) -> tuple[float, float]:
    """(server cores, cores of everything else) between two times, from the samples nearest them."""
    inside = [sample for sample in samples if lo - 1e-9 <= sample[0] <= hi + 1e-9]
    if len(inside) < 2:
        return math.nan, math.nan
    first, last = inside[0], inside[-1]
    span = last[0] - first[0]
    server = (last[3] - first[3]) / span
    return server, (last[4] - first[4]) / span - server


def rss_slope_mib_per_10min(samples: list[tuple[float, ...]], since_s: float = 0.0) -> float:
    points = np.array([(sample[0], sample[1]) for sample in samples if sample[0] >= since_s])
    if len(points) < 3:
        return math.nan
    slope = np.polyfit(points[:, 0], points[:, 1], 1)[0]
    return float(slope) * 600.0


def summarise(phase: PhaseResult, duration_s: float) -> dict[str, Any]:
    records = phase.records
    latency = records[:, 5] - records[:, 3]
    service = records[:, 5] - records[:, 4]
    p50, p99 = percentiles_ms(latency)
    s50, s99 = percentiles_ms(service)
    minutes = []
    for m in range(math.ceil(duration_s / 60.0)):
        sel = (records[:, 3] >= 60.0 * m) & (records[:, 3] < 60.0 * (m + 1))
        m50, m99 = percentiles_ms(latency[sel])
        minutes.append(
            {
                "minute": m + 1,
                "requests": int(sel.sum()),
                **status_classes(records[sel, 2]),
                "p50_ms": m50,
                "p99_ms": m99,
                "max_ms": float(latency[sel].max() * 1e3) if sel.any() else math.nan,
            }
        )
        cores, rest = server_cpu(phase.rss, 60.0 * m, 60.0 * (m + 1))
        answered = (records[:, 5] >= 60.0 * m) & (records[:, 5] < 60.0 * (m + 1))
        minutes[-1].update(
            {
                "server_cores": cores,
                "other_cores": rest,
                "answered": int(answered.sum()),
                "server_cpu_ms_per_answer": cores * 60e3 / max(int(answered.sum()), 1),
            }
        )
    by_kind = {}
    for kind, code in KIND_CODE.items():
        sel = records[:, 1] == code
        if sel.any():
            k50, k99 = percentiles_ms(latency[sel])
            by_kind[kind] = {"requests": int(sel.sum()), "p50_ms": k50, "p99_ms": k99}
    rss = phase.rss
    errors: Counter[str] = Counter()
    statuses: Counter[str] = Counter()
    for report in phase.reports:
        errors.update(report["errors"])
        statuses.update(report["statuses"])
    full_minutes = [m for m in minutes if m["requests"]]
    return {
        "requests": len(records),
        **status_classes(records[:, 2]),
        "unsent": sum(r["unsent"] for r in phase.reports),
        "throughput_per_s": len(records) / duration_s,
        "latency_p50_ms": p50,
        "latency_p99_ms": p99,
        "latency_max_ms": float(latency.max() * 1e3) if len(latency) else math.nan,
        "service_p50_ms": s50,
        "service_p99_ms": s99,
        "first_minute": full_minutes[0] if full_minutes else None,
        "last_minute": full_minutes[-1] if full_minutes else None,
        "minutes": minutes,
        "by_kind": by_kind,
        "rss_start_mib": rss[0][1] if rss else math.nan,
        "rss_end_mib": rss[-1][1] if rss else math.nan,
        "rss_max_mib": max(sample[1] for sample in rss) if rss else math.nan,
        "pss_start_mib": rss[0][2] if rss else math.nan,
        "pss_end_mib": rss[-1][2] if rss else math.nan,
        "rss_slope_mib_per_10min": rss_slope_mib_per_10min(rss),
        "rss_slope_second_half_mib_per_10min": rss_slope_mib_per_10min(rss, duration_s / 2.0),
        "client_errors": dict(errors.most_common(20)),
        "assessments": dict(statuses),
    }


def plot(path: Path, phase: PhaseResult, title: str, bin_s: float = 10.0) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = phase.records
    latency = (records[:, 5] - records[:, 3]) * 1e3
    edges = np.arange(0.0, records[:, 3].max() + bin_s, bin_s) if len(records) else np.array([0.0])
    centres, p50, p99, pmax, rate = [], [], [], [], []
    for lo in edges[:-1]:
        sel = (records[:, 3] >= lo) & (records[:, 3] < lo + bin_s)
        if sel.any():
            centres.append((lo + bin_s / 2) / 60.0)
            q = np.percentile(latency[sel], [50, 99, 100])
            p50.append(q[0])
            p99.append(q[1])
            pmax.append(q[2])
            answered = (records[:, 5] >= lo) & (records[:, 5] < lo + bin_s)
            rate.append(answered.sum() / bin_s)
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    axes[0].semilogy(centres, p50, label="p50")
    axes[0].semilogy(centres, p99, label="p99")
    axes[0].semilogy(centres, pmax, ":", label="max", alpha=0.6)
    axes[0].set_ylabel(f"latency per {bin_s:g} s [ms]")
    axes[0].legend()
    axes[0].set_title(title, fontsize=9)
    axes[1].plot(centres, rate)
    bad = records[(records[:, 2] >= 500) | (records[:, 2] == 0)]
    if len(bad):
        axes[1].plot(bad[:, 3] / 60.0, np.zeros(len(bad)), "rx", label="5xx / no answer")
        axes[1].legend()
    axes[1].set_ylabel("answers/s")
    minutes = [sample[0] / 60.0 for sample in phase.rss]
    axes[2].plot(minutes, [sample[1] for sample in phase.rss], label="RSS (sum)")
    axes[2].plot(minutes, [sample[2] for sample in phase.rss], label="PSS (sum)")
    axes[2].set_ylabel("server memory [MiB]")
    axes[2].set_xlabel("time since the soak started [min]")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--database-url",
        help="a database of its own, never a shared one: it is migrated and written to "
        "(default: a fresh SQLite file in a temporary directory)",
    )
    parser.add_argument("--workers", type=int, default=1, help="uvicorn workers of the server (default 1)")
    parser.add_argument(
        "--feature-processes",
        default="auto",
        help="LUBMON_FEATURE_PROCESSES of the server: a number per worker, or auto (lubmon's default)",
    )
    parser.add_argument(
        "--duration", type=float, default=600.0, help="length of the open-loop soak [s] (default 600)"
    )
    parser.add_argument(
        "--fraction", type=float, default=0.7, help="soak rate as a fraction of the capacity (default 0.7)"
    )
    parser.add_argument(
        "--rate", type=float, help="soak rate [requests/s]; skips the capacity ramp (default: measure it)"
    )
    parser.add_argument(
        "--ramp",
        default="1,2,4,8,16",
        help="concurrencies of the closed-loop capacity ramp, comma-separated (default 1,2,4,8,16)",
    )
    parser.add_argument("--ramp-step", type=float, default=20.0, help="seconds per ramp step (default 20)")
    parser.add_argument(
        "--ramp-warmup",
        type=float,
        default=40.0,
        help="closed-loop load on the ramp's assets before the ramp, not counted [s] (default 40; 0: none)",
    )
    parser.add_argument(
        "--clients", type=int, default=16, help="gateways (threads, 2 assets each) in the soak (default 16)"
    )
    parser.add_argument("--client-processes", type=int, default=2, help="client processes (default 2)")
    parser.add_argument("--rss-every", type=float, default=5.0, help="RSS sampling period [s] (default 5)")
    parser.add_argument(
        "--max-p99-ratio", type=float, default=2.0, help="fail if last/first minute p99 exceeds (default 2)"
    )
    parser.add_argument(
        "--max-rss-slope",
        type=float,
        default=10.0,
        help="fail if the RSS slope over the second half exceeds this [MiB per 10 min] (default 10)",
    )
    parser.add_argument("--out", type=Path, default=OUT_DIR, help=f"output directory (default {OUT_DIR})")
    parser.add_argument("--seed", type=int, default=1, help="seed of assets, lives and signals (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (minute lines only)")
    args = parser.parse_args()

    args.out.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    prefix = f"s{stamp[2:8]}{stamp[9:15]}"
    engine_name = "postgresql" if (args.database_url or "").startswith("postgres") else "sqlite"
    stem = args.out / f"soak-{stamp}-{engine_name}"
    scratch = Path(tempfile.mkdtemp(prefix="lubmon-soak-"))
    url = args.database_url or f"sqlite:///{scratch / 'lubmon.db'}"
    migrate.upgrade(url)
    load_start = os.getloadavg()
    server = Server(url, args.workers, scratch, args.feature_processes)
    asked = Settings(workers=args.workers, feature_processes=args.feature_processes)
    each_worker = feature_processes_of(asked)
    try:  # from here on the server is stopped whatever happens
        print(
            f"lubmon serve pid {server.process.pid} on port {server.port}: {engine_name}, {args.workers} "
            f"worker(s), feature processes {args.feature_processes} (each worker: {each_worker}); "
            f"{available_cpus():.3g} CPUs, load average "
            f"{load_start[0]:.2f} {load_start[1]:.2f} {load_start[2]:.2f}; output {stem}.*",
            flush=True,
        )
        wall0, mono0 = time.time(), time.monotonic()
        cold_rss = tree_memory_mib(server.process.pid)
        result: dict[str, Any] = {
            "command": " ".join([sys.executable, *sys.argv]),
            "started": stamp,
            "database": engine_name,
            "workers": args.workers,
            "feature_processes": args.feature_processes,
            "feature_processes_per_worker": each_worker,
            "cores": os.cpu_count(),
            "load_average_start": load_start,
            "rss_after_start_mib": cold_rss[0],
            "server_processes": cold_rss[2],
            "cycle": CYCLE_COUNTS,
        }
        ramp: list[dict[str, Any]] = []
        if args.rate is None:
            concurrencies = [int(c) for c in args.ramp.split(",")]
            # One set of ramp assets, warmed up first: a step then meets assets in their steady state
            # (histories long enough for full /history pages, classifiers past warming up), as the
            # soak's assets are for most of the soak. Fresh assets per step made the ramp overstate
            # what one worker sustains (measured: 7 ms of server CPU per request against 8-12 ms).
            ramp_specs = create_gateways(
                server, f"{prefix}-ramp", max(concurrencies), 600.0, args.seed + 50, wall0, mono0
            )

            def closed_loop(specs: list[GatewaySpec], seconds: float, tag: str, label: str) -> PhaseResult:
                plans = [
                    ClientPlan(server.port, part, "closed", seconds, bank_seed=args.seed + 100 + i, tag=tag)
                    for i, part in enumerate(split(specs, min(args.client_processes, len(specs))))
                ]
                return run_phase(
                    plans,
                    server,
                    wall0,
                    mono0,
                    rss_every_s=args.rss_every,
                    minute_lines=False,
                    progress=not args.no_progress,
                    label=label,
                )

            if args.ramp_warmup > 0:
                closed_loop(ramp_specs, args.ramp_warmup, "w", "ramp warm-up")
                print(f"ramp warm-up: {args.ramp_warmup:.0f} s closed loop on the ramp's assets", flush=True)
            for step, concurrency in enumerate(concurrencies):
                phase = closed_loop(
                    ramp_specs[:concurrency], args.ramp_step, f"r{step}", f"ramp {concurrency}"
                )
                warm = min(3.0, args.ramp_step / 4)
                done = phase.records[:, 5]
                steady = phase.records[(done >= warm) & (done < args.ramp_step)]
                p50, p99 = percentiles_ms(steady[:, 5] - steady[:, 4])
                row = {
                    "concurrency": concurrency,
                    "throughput_per_s": len(steady) / (args.ramp_step - warm),
                    **status_classes(steady[:, 2]),
                    "p50_ms": p50,
                    "p99_ms": p99,
                    "server_cores": phase.cpu["server_cores"],
                    "other_cores": phase.cpu["other_cores"],
                }
                ramp.append(row)
                print(
                    f"ramp: {concurrency:3d} clients, closed loop: {row['throughput_per_s']:6.1f} "
                    "requests/s, "
                    f"p50 {p50:6.1f} ms, p99 {p99:7.1f} ms, 4xx {row['4xx']}, 5xx {row['5xx']}, "
                    f"no answer {row['no_answer']}; server CPU {row['server_cores']:.2f} cores, other "
                    f"work {row['other_cores']:.2f}",
                    flush=True,
                )
            capacity = max(row["throughput_per_s"] for row in ramp)
            if not capacity > 0:
                raise RuntimeError("the ramp measured no throughput")
            rate = args.fraction * capacity
            print(f"capacity {capacity:.1f} requests/s; soak at {args.fraction:.0%}: {rate:.1f} requests/s")
        else:
            capacity, rate = math.nan, args.rate
        result.update(ramp=ramp, capacity_per_s=capacity, fraction=args.fraction, rate_per_s=rate)

        specs = create_gateways(
            server, f"{prefix}-soak", args.clients, args.duration, args.seed, wall0, mono0
        )
        per_gateway = rate / args.clients
        # Stagger the gateways' schedules so that the sum of them is evenly spaced.
        offsets = [g / rate for g in range(args.clients)]
        indexed = list(zip(specs, offsets, strict=True))
        plans = [
            ClientPlan(
                server.port,
                [spec for spec, _ in part],
                "open",
                args.duration,
                rate_per_gateway=per_gateway,
                offsets_s=[offset for _, offset in part],
                bank_seed=args.seed + 200 + i,
            )
            for i, part in enumerate(split(indexed, args.client_processes))
        ]
        print(
            f"soak: {args.duration:.0f} s at {rate:.1f} requests/s ({args.clients} gateways, "
            f"{per_gateway:.2f}/s each, {args.client_processes} client processes)",
            flush=True,
        )
        soak = run_phase(
            plans,
            server,
            wall0,
            mono0,
            rss_every_s=args.rss_every,
            minute_lines=True,
            progress=not args.no_progress,
            label="soak",
        )
        summary = summarise(soak, args.duration)
        summary["cpu"] = soak.cpu
        summary["load_average_end"] = os.getloadavg()
        # Every acknowledged observation is one assessment: the latest sequence number says so.
        acknowledged: Counter[str] = Counter()
        for report in soak.reports:
            acknowledged.update(report["acknowledged"])
        mismatches = []
        for spec in specs:
            for asset, setup in ((spec.sensor_asset, 1), (spec.indicator_asset, 0)):
                status, answer = request(server.port, "GET", f"/v1/assets/{asset}/stage")
                sequence = (orjson.loads(answer).get("assessment") or {}).get("sequence", 0)
                if status != 200 or sequence != acknowledged[asset] + setup:
                    mismatches.append(
                        f"{asset}: sequence {sequence}, acknowledged {acknowledged[asset] + setup}"
                    )
        summary["sequence_mismatches"] = mismatches
        result["soak"] = summary
    finally:
        server.stop()
        for log in scratch.glob("serve-*.log"):
            shutil.copy(log, f"{stem}-server.log")
        shutil.rmtree(scratch, ignore_errors=True)

    np.savez_compressed(
        f"{stem}.npz",
        records=soak.records,
        columns=np.array(["gateway", "kind", "status", "scheduled_s", "sent_s", "done_s"]),
        kinds=np.array(KINDS),
        rss=np.array(soak.rss),
    )
    result["rss_samples"] = soak.rss
    Path(f"{stem}.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    title = (
        f"lubmon soak, {engine_name}, {args.workers} worker(s): {summary['requests']} requests at "
        f"{rate:.1f}/s ({args.fraction:.0%} of {capacity:.1f}/s), {os.cpu_count()} shared cores"
    )
    plot(Path(f"{stem}.png"), soak, title)

    share = "given" if args.rate else f"{args.fraction:.0%} of a measured capacity of {capacity:.1f}/s"
    first, last = summary["first_minute"], summary["last_minute"]
    cpu = summary["cpu"]
    print(
        f"\nsoak summary ({engine_name}, {args.workers} worker(s), {args.duration:.0f} s at {rate:.1f} "
        f"requests/s, {share}):\n"
        f"  requests {summary['requests']} ({summary['throughput_per_s']:.1f}/s), 2xx {summary['2xx']}, "
        f"5xx {summary['5xx']}, 4xx {summary['4xx']}, no answer {summary['no_answer']}, "
        f"not sent {summary['unsent']}\n"
        f"  latency from schedule: p50 {summary['latency_p50_ms']:.1f} ms, p99 "
        f"{summary['latency_p99_ms']:.1f} ms, max {summary['latency_max_ms']:.0f} ms; service time p50 "
        f"{summary['service_p50_ms']:.1f} ms, p99 {summary['service_p99_ms']:.1f} ms\n"
        f"  first minute p50 {first['p50_ms']:.1f} / p99 {first['p99_ms']:.1f} ms, last minute p50 "
        f"{last['p50_ms']:.1f} / p99 {last['p99_ms']:.1f} ms (ratio {last['p99_ms'] / first['p99_ms']:.2f}); "
        f"server CPU per answer {first['server_cpu_ms_per_answer']:.1f} -> "
        f"{last['server_cpu_ms_per_answer']:.1f} ms\n"
        f"  server RSS start {summary['rss_start_mib']:.1f} MiB, end {summary['rss_end_mib']:.1f} MiB, "
        f"max {summary['rss_max_mib']:.1f} MiB; slope {summary['rss_slope_mib_per_10min']:+.2f} MiB/10 min "
        f"(second half {summary['rss_slope_second_half_mib_per_10min']:+.2f}); PSS "
        f"{summary['pss_start_mib']:.1f} -> {summary['pss_end_mib']:.1f} MiB\n"
        f"  CPU [cores of {os.cpu_count()}]: server {cpu['server_cores']:.2f}, clients "
        f"{cpu['clients_cores']:.2f}, everything else on the machine {cpu['other_cores']:.2f}; load "
        f"average at the end {summary['load_average_end'][0]:.2f}\n"
        f"  assessments answered: {dict(sorted(summary['assessments'].items()))}; sequence mismatches: "
        f"{len(summary['sequence_mismatches'])}"
    )
    for kind, row in summary["by_kind"].items():
        print(
            f"    {kind:<10} {row['requests']:6d} requests, p50 {row['p50_ms']:6.1f} ms, "
            f"p99 {row['p99_ms']:7.1f} ms"
        )
    for error, count in summary["client_errors"].items():
        print(f"  error x{count}: {error}")
    for mismatch in summary["sequence_mismatches"][:10]:
        print(f"  mismatch: {mismatch}")
    print(f"  wrote {stem}.json, .npz, .png and -server.log")
    failures = []
    if summary["5xx"] or summary["no_answer"]:
        failures.append(f"{summary['5xx']} 5xx and {summary['no_answer']} requests without an answer")
    if last["p99_ms"] > args.max_p99_ratio * first["p99_ms"]:
        failures.append(f"p99 grew {last['p99_ms'] / first['p99_ms']:.2f}x from the first to the last minute")
    if summary["rss_slope_second_half_mib_per_10min"] > args.max_rss_slope:
        failures.append(f"RSS grows {summary['rss_slope_second_half_mib_per_10min']:.1f} MiB/10 min")
    if summary["sequence_mismatches"]:
        failures.append(f"{len(summary['sequence_mismatches'])} assets' sequence != acknowledged")
    print("FAIL: " + "; ".join(failures) if failures else "PASS: no 5xx, p99 stable, RSS flat")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
