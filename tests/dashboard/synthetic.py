"""Synthetic runs for the dashboard tests, built through the public v1 API exactly as a
task manager and workers would (post a generation, claim its jobs, post results with
metrics and a ground track), with made-up fitnesses instead of simulations, so seeding
takes a second or two. Loaded by conftest.py and handed out by the `synth` fixture.
"""

from __future__ import annotations

import io
import math
from typing import Any

import requests

WORKER = "dash-host-4242-0"


class Api:
    """The few v1 calls the fixtures need, over plain requests (one session)."""

    def __init__(self, url: str, token: str | None = None) -> None:
        self.base = url.rstrip("/") + "/api/v1"
        self.session = requests.Session()
        if token:
            self.session.headers["Authorization"] = f"Bearer {token}"

    def call(self, method: str, path: str, **kw: Any) -> Any:
        resp = self.session.request(method, self.base + path, timeout=30, **kw)
        if resp.status_code >= 400:
            raise AssertionError(f"{method} {path} -> {resp.status_code}: {resp.text[:300]}")
        return resp.json() if resp.content else None

    def get(self, path: str, **params: Any) -> Any:
        return self.call("GET", path, params={k: v for k, v in params.items() if v is not None})

    def post(self, path: str, body: dict[str, Any]) -> Any:
        return self.call("POST", path, json=body)

    def patch_run(self, run_id: str, **body: Any) -> Any:
        return self.call("PATCH", f"/runs/{run_id}", json=body)

    def put_artifact(self, run_id: str, name: str, data: bytes, content_type: str) -> Any:
        return self.call(
            "PUT",
            f"/runs/{run_id}/artifacts/{name}",
            data=data,
            headers={"Content-Type": content_type},
        )

    def claim(self, run_id: str, n: int) -> list[dict[str, Any]]:
        return self.post(
            "/jobs/claim", {"worker_id": WORKER, "max_jobs": n, "wait_s": 0, "run_id": run_id}
        )["jobs"]


def _path(fitness: float, heading: float, wiggle: float) -> list[list[float]]:
    """A plausible ground track of 200 points whose end is `fitness` metres from the start."""
    pts = []
    for k in range(200):
        s = k / 199
        a = heading + wiggle * math.sin(3.0 * s)
        pts.append([round(20.0 * s, 3), fitness * s * math.cos(a), fitness * s * math.sin(a)])
    end = math.hypot(pts[-1][1], pts[-1][2]) or 1.0
    return [[t, x * fitness / end, y * fitness / end] for t, x, y in pts]


def _trial_fitness(generation: int, index: int, trial: int, kind: str) -> float:
    # improves with the generation, spreads within it, differs a little between trials
    spread = math.sin(1.7 * index + 0.3 * generation) * 0.5 + 0.5
    base = 0.25 + 0.12 * generation + 0.2 * spread + 0.03 * ((trial * 7 + index) % 3)
    if kind == "benchmark":
        return -20.0 / (1.0 + base)  # negated function value: below zero, rising to zero
    return base


def finish_jobs(api: Api, jobs: list[dict[str, Any]], kind: str) -> None:
    """Post a made-up result, with metrics and (locomotion) a ground track, for each job."""
    evaluations: dict[str, dict[str, Any]] = {}
    for job in jobs:
        ev = evaluations.get(job["evaluation_id"]) or api.get(
            f"/evaluations/{job['evaluation_id']}"
        )
        evaluations[ev["id"]] = ev
        f = _trial_fitness(ev["generation"], ev["index"], job["trial"], kind)
        metrics: dict[str, Any] = {"distance": f, "energy_j": 10.0 + ev["index"], "flipped": False}
        if kind == "locomotion":
            metrics.update(joint_power_peak_w=2.3 + 0.01 * ev["index"], joint_power_mean_w=0.8,
                           speed_limit_frac=0.12, torque_limit_frac=0.31)
            metrics["path"] = _path(
                f, heading=0.4 * math.sin(ev["index"]), wiggle=0.3 + 0.1 * job["trial"]
            )
        body = {"worker_id": WORKER, "lease_token": job["lease_token"], "fitness": f, "metrics": metrics, "wall_time_s": 0.01}
        assert api.post(f"/jobs/{job['job_id']}/result", body)["accepted"]


def complete_jobs(api: Api, run_id: str, kind: str) -> int:
    """Claim every pending job of the run and post results; returns how many."""
    done = 0
    while jobs := api.claim(run_id, 100):
        finish_jobs(api, jobs, kind)
        done += len(jobs)
    return done


def post_generation(api: Api, run: dict[str, Any], generation: int, size: int) -> list[str]:
    dim = run["dimension"]
    params = [[math.sin(1.3 * i + 0.7 * j + generation) for j in range(dim)] for i in range(size)]
    body = {"generation": generation, "batch_key": f"g{generation}", "params": params}
    ids = api.post(f"/runs/{run['id']}/evaluations", body)["ids"]
    api.patch_run(run["id"], generation=generation)
    return ids


def tiny_gif() -> bytes:
    from PIL import Image

    frames = [Image.new("RGB", (96, 64), (30 + 40 * i, 90, 150)) for i in range(4)]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=150, loop=0)
    return buf.getvalue()


def seed_runs(
    api: Api, *, generations: int = 6, population: int = 8
) -> tuple[dict, dict, list[dict]]:
    """A finished locomotion run with a best.gif, and a running benchmark run whose
    latest generation is partly pending and partly running (the held jobs are returned)."""
    loco = api.post(
        "/runs",
        {
            "name": "quadruped-cpg-ga",
            "problem": {
                "kind": "locomotion",
                "robot": {"preset": "quadruped"},
                "controller": {"type": "cpg"},
                "sim": {"duration_s": 20.0},
            },
            "algorithm": {"name": "ga", "options": {}},
            "budget": {"max_evaluations": generations * population, "max_generations": None},
            "trials": 3,
            "aggregate": "min",
            "seed": 7,
        },
    )
    for g in range(generations):
        post_generation(api, loco, g, population)
        complete_jobs(api, loco["id"], "locomotion")
    api.patch_run(loco["id"], status="finished")
    api.put_artifact(loco["id"], "best.gif", tiny_gif(), "image/gif")

    bench = api.post(
        "/runs",
        {
            "name": "rosenbrock-cma",
            "problem": {"kind": "benchmark", "function": "rosenbrock", "dimension": 6},
            "algorithm": {"name": "cma-es", "options": {}},
            "budget": {"max_evaluations": 400, "max_generations": None},
            "trials": 3,
            "aggregate": "min",
            "seed": 3,
        },
    )
    for g in range(generations - 2):
        post_generation(api, bench, g, population)
        complete_jobs(api, bench["id"], "benchmark")
    post_generation(api, bench, generations - 2, population)
    held = api.claim(bench["id"], 2)
    return api.get(f"/runs/{loco['id']}"), api.get(f"/runs/{bench['id']}"), held
