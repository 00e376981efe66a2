"""`make bench`: viapoint's performance figures, measured side by side in one run.

Writes ``bench/results.json`` (with the machine) and ``bench/scaling.png`` and prints
a table.  Every figure is a median over repeats with its min and max; ratios are
taken between figures measured in this run.  Nothing here is a test.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from viapoint.env import Problem
from viapoint.optimizers import minimize
from viapoint.optimizers.solve import software_versions

OUT = Path(__file__).resolve().parent
STUDY_CPU_S = {"paper-two-link": {"test1": 81, "test2": 83, "test3": 129},
               "paper-elbow": {"test1": 251, "test2": 259, "test3": 403}}


def timed(function, repeats: int) -> dict:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times), "repeats": repeats}


def machine() -> dict:
    cpu = "unknown"
    with contextlib.suppress(OSError, StopIteration), open("/proc/cpuinfo") as info:
        cpu = next(line.split(":", 1)[1].strip() for line in info if line.startswith("model name"))
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), **software_versions()}


def raw_calls(problem: Problem, x: np.ndarray, samples: int):
    """The PyBullet calls one evaluation needs, and nothing else, for the same samples."""
    spline = problem.spline(x)
    k = problem.scenario.collision_oversampling
    fine = spline.sample_uniform((samples - 1) * k + 1)
    motion = spline.sample_uniform(samples)
    scene, client = problem.scene, problem.scene.client
    args = [(a.tolist(), b.tolist(), c.tolist()) for a, b, c in
            zip(scene._full_dof(motion.q), scene._full_dof(motion.qd), scene._full_dof(motion.qdd), strict=True)]
    bullet = [scene._obstacle_bodies[i] for i in np.flatnonzero(~scene._analytic)]
    targets = [[[float(v)] for v in q] for q in fine.q]

    def calls():
        for a, b, c in args:
            client.calculateInverseDynamics(scene.body, a, b, c)
        if bullet:
            for target in targets:
                client.resetJointStatesMultiDof(scene.body, scene.joint_indices, target)
                for body in bullet:
                    client.getClosestPoints(scene.body, body, 10.0)

    def naive():  # every distance through PyBullet, as a plain implementation would do
        calls()
        if not bullet:
            for target in targets:
                client.resetJointStatesMultiDof(scene.body, scene.joint_indices, target)
                for body in scene._obstacle_bodies:
                    client.getClosestPoints(scene.body, body, 10.0)

    return calls, naive


def evaluation_cost(repeats: int) -> list[dict]:
    rows = []
    for scenario in ("paper-two-link", "paper-elbow", "iiwa-reach"):
        for samples in (50, 200):
            with Problem(scenario, samples=samples) as problem:
                x = problem.initial_x
                calls, naive = raw_calls(problem, x, samples)
                evaluation = timed(lambda p=problem, x=x: p.evaluate(x), repeats)
                raw = timed(calls, repeats)
                plain = timed(naive, repeats)
            rows.append({"scenario": scenario, "samples": samples, "evaluation": evaluation, "raw_calls": raw,
                         "all_distances_through_pybullet": plain,
                         "overhead": evaluation["median_s"] / raw["median_s"],
                         "speedup_over_plain_pybullet": plain["median_s"] / evaluation["median_s"]})
    return rows


def time_to_solution(repeats: int) -> list[dict]:
    rows = []
    for scenario in ("paper-two-link", "paper-elbow"):
        for variant in ("test1", "test2", "test3"):
            for optimizer in ("bfgs", "cmaes"):
                with Problem(scenario, variant=variant) as problem:
                    outcomes: list = []

                    def run(p=problem, o=optimizer, out=outcomes):
                        out.append(minimize(p, o, seed=0))

                    wall = timed(run, repeats)
                    result = outcomes[-1]
                    report = problem.report(result.x).metrics
                rows.append({"scenario": scenario, "variant": variant, "optimizer": optimizer, "wall": wall,
                             "evaluations": result.evaluations, "objective": report["objective"],
                             "collision_free": not report["collision"],
                             "study_cpu_s": STUDY_CPU_S[scenario][variant]})
    return rows


def scaling(repeats: int) -> dict:
    by_samples = []
    with Problem("paper-elbow") as problem:
        for samples in (25, 50, 100, 200, 400):
            t = timed(lambda s=samples: problem.evaluate(problem.initial_x, samples=s), repeats)
            by_samples.append({"samples": samples, **t})
    by_dof = []
    for scenario, dof in (("paper-two-link", 2), ("paper-elbow", 3), ("iiwa-reach", 7)):
        with Problem(scenario) as problem:
            by_dof.append({"scenario": scenario, "dof": dof,
                           **timed(lambda p=problem: p.evaluate(p.initial_x), repeats)})
    n = np.log([r["samples"] for r in by_samples])
    slope = float(np.polyfit(n, np.log([r["median_s"] for r in by_samples]), 1)[0])
    population = {scenario: population_speedup(scenario, generations)
                  for scenario, generations in (("paper-elbow", 60), ("iiwa-reach", 8))}
    return {"by_samples": by_samples, "log_log_slope_samples": slope, "by_dof": by_dof,
            "cmaes_population": population}


def population_speedup(scenario: str, generations: int, popsize: int = 24) -> dict:
    """CMA-ES-sized populations evaluated serially and on 2 warm worker processes."""
    from viapoint.optimizers.objective import Objective
    from viapoint.optimizers.pool import problem_pool

    with Problem(scenario) as problem:
        rng = np.random.default_rng(0)
        populations = [rng.uniform(-1, 1, (popsize, problem.layout.size)) for _ in range(generations)]

        def run(objective):
            for population in populations:
                objective.batch(population)

        serial = timed(lambda: run(Objective(problem, 10**9)), 3)
        with problem_pool(problem, 2) as pool:
            Objective(problem, 10**9, executor=pool).batch(populations[0])  # start the workers
            parallel = timed(lambda: run(Objective(problem, 10**9, executor=pool)), 3)
    return {"workers_1": serial, "workers_2": parallel, "speedup": serial["median_s"] / parallel["median_s"],
            "generations": generations, "popsize": popsize}


def scaling_figure(result: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    from viapoint.env.figures import save_figure

    figure = Figure(figsize=(10, 4))
    ax = figure.add_subplot(1, 2, 1)
    rows = result["by_samples"]
    ax.loglog([r["samples"] for r in rows], [1e3 * r["median_s"] for r in rows], "o-")
    ax.set_xlabel("samples N")
    ax.set_ylabel("one evaluation (ms)")
    ax.set_title(f"paper-elbow: slope {result['log_log_slope_samples']:.2f} (log-log)")
    ax.grid(alpha=0.3, which="both")
    ax = figure.add_subplot(1, 2, 2)
    rows = result["by_dof"]
    ax.bar([f"{r['dof']} DoF\n{r['scenario']}" for r in rows], [1e3 * r["median_s"] for r in rows])
    ax.set_ylabel("one evaluation, N = 50 (ms)")
    ax.set_title("by degrees of freedom")
    figure.tight_layout()
    save_figure(figure, path)


def service(requests_per_client: int = 40) -> list[dict]:
    """Submissions per second and latency against a real server on loopback."""
    import tempfile

    import httpx

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    folder = tempfile.mkdtemp()
    process = subprocess.Popen([sys.executable, "-m", "viapoint.cli", "serve", "--port", str(port),
                                "--db", f"{folder}/bench.db", "--workers", "1"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(200):
            try:
                httpx.get(url + "/health", timeout=1)
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        body = {"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 5}
        rows = []
        for clients in (1, 8, 20):
            latencies: list[float] = []
            lock = threading.Lock()

            def client_loop(lock=lock, latencies=latencies):
                with httpx.Client(base_url=url, timeout=60) as client:
                    for _ in range(requests_per_client):
                        started = time.perf_counter()
                        response = client.post("/jobs", json=body)
                        elapsed = time.perf_counter() - started
                        assert response.status_code == 202
                        with lock:
                            latencies.append(elapsed)

            threads = [threading.Thread(target=client_loop) for _ in range(clients)]
            started = time.perf_counter()
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            wall = time.perf_counter() - started
            rows.append({"clients": clients, "submissions": len(latencies),
                         "per_second": len(latencies) / wall,
                         "p50_ms": 1e3 * float(np.percentile(latencies, 50)),
                         "p99_ms": 1e3 * float(np.percentile(latencies, 99))})
        return rows
    finally:
        process.terminate()
        process.wait(timeout=30)


def env_steps(steps: int = 2000) -> list[dict]:
    """Steps per second of the gymnasium env: one env, and sync/async vector envs of 2."""
    import gymnasium as gym

    import viapoint.env as viapoint_env

    rows = []
    single = gym.make("viapoint/TwoLinkPlanar-v0")
    single.reset(seed=0)
    single.action_space.seed(0)
    actions = np.array([single.action_space.sample() for _ in range(steps)])
    started = time.perf_counter()
    for action in actions:
        single.step(action)
    rows.append({"mode": "single", "envs": 1, "steps_per_s": steps / (time.perf_counter() - started)})
    single.close()
    for mode in ("sync", "async"):
        vector = viapoint_env.make_vec("viapoint/TwoLinkPlanar-v0", 2, vectorization_mode=mode)
        vector.reset(seed=0)
        batches = actions.reshape(steps // 2, 2, -1)
        vector.step(batches[0])
        started = time.perf_counter()
        for batch in batches:
            vector.step(batch)
        rows.append({"mode": mode, "envs": 2, "steps_per_s": steps / (time.perf_counter() - started)})
        vector.close()
    return rows


SECTIONS = ("evaluation_cost", "time_to_solution", "scaling", "env_steps", "service")


def main() -> int:
    quick = "--quick" in sys.argv
    only = [a.split("=", 1)[1] for a in sys.argv if a.startswith("--only=")]
    wanted = only or list(SECTIONS)
    repeats = 5 if quick else 21
    started = time.perf_counter()
    results = {"machine": machine(), "when": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
    runs = {
        "evaluation_cost": lambda: evaluation_cost(repeats),
        "time_to_solution": lambda: time_to_solution(1 if quick else 3),
        "scaling": lambda: scaling(repeats),
        "env_steps": lambda: env_steps(500 if quick else 2000),
        "service": lambda: service(10 if quick else 40),
    }
    for name in wanted:
        results[name] = runs[name]()
    results["bench_wall_s"] = time.perf_counter() - started
    if only:
        print(json.dumps(results, indent=1))
        return 0
    (OUT / "results.json").write_text(json.dumps(results, indent=1))
    scaling_figure(results["scaling"], OUT / "scaling.png")
    print(table(results))
    print(f"\nwritten: {OUT / 'results.json'}, {OUT / 'scaling.png'} ({results['bench_wall_s']:.0f} s)")
    return 0


def table(results: dict) -> str:
    m = results["machine"]
    lines = [f"machine: {m['cpu']}, {m['cores']} cores, python {m['python']}, pybullet {m['pybullet']}", "",
             "evaluation (median ms)       N    eval   raw PyBullet  overhead  all-PyBullet  speed-up"]
    for r in results["evaluation_cost"]:
        lines.append(f"  {r['scenario']:16s} {r['samples']:6d} {1e3 * r['evaluation']['median_s']:7.2f} "
                     f"{1e3 * r['raw_calls']['median_s']:11.2f} {r['overhead']:9.2f} "
                     f"{1e3 * r['all_distances_through_pybullet']['median_s']:12.2f} "
                     f"{r['speedup_over_plain_pybullet']:9.2f}")
    lines += ["", "time to solution             optimizer  wall (s)  evaluations  cost   collision-free  study CPU (s)"]
    for r in results["time_to_solution"]:
        lines.append(f"  {r['scenario']:16s} {r['variant']} {r['optimizer']:9s} {r['wall']['median_s']:8.2f} "
                     f"{r['evaluations']:11d} {r['objective']:7.3f} {r['collision_free']!s:>14s} "
                     f"{r['study_cpu_s']:11d}")
    s = results["scaling"]
    lines += ["", "gymnasium env (TwoLinkPlanar-v0)  " + ", ".join(
        f"{r['mode']} x{r['envs']}: {r['steps_per_s']:.0f} steps/s" for r in results["env_steps"])]
    lines += ["", f"evaluation time ~ N^{s['log_log_slope_samples']:.2f} (paper-elbow, N = 25..400); by DoF: "
              + ", ".join(f"{r['dof']}: {1e3 * r['median_s']:.2f} ms" for r in s["by_dof"]),
              "CMA-ES population (24) on 2 workers vs 1: " + ", ".join(
                  f"{k} {v['speedup']:.2f}x" for k, v in s["cmaes_population"].items()), "",
              "service (loopback)  clients  submissions/s  p50 (ms)  p99 (ms)"]
    for r in results["service"]:
        lines.append(f"  {r['clients']:24d} {r['per_second']:14.1f} {r['p50_ms']:9.1f} {r['p99_ms']:9.1f}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
