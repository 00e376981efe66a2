"""`make bench`: viapoint's performance figures, measured side by side in one run.

Writes ``bench/results.json`` (with the machine) and ``bench/scaling.png`` and prints
a table.  Every figure is a median over repeats with its min and max; ratios are
taken between figures measured in this run.  Nothing here is a test.
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bench.load import httpx_round, keepalive_round
from viapoint.env import Problem, kernel_threads, set_kernel_threads
from viapoint.optimizers import machine_info, minimize, optimizer_spec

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


def raw_calls(problem: Problem, x: np.ndarray, samples: int):
    """The PyBullet calls an evaluation through PyBullet needs, and nothing else, for the same
    samples: inverse dynamics on the cost grid, closest points on the collision grid."""
    spline = problem.spline(x)
    k = problem.scenario.collision_oversampling
    fine = spline.sample_uniform((samples - 1) * k + 1)
    motion = spline.sample_uniform(samples)
    scene, client = problem.scene, problem.scene.client
    args = [(a.tolist(), b.tolist(), c.tolist()) for a, b, c in
            zip(scene._full_dof(motion.q), scene._full_dof(motion.qd), scene._full_dof(motion.qdd), strict=True)]
    targets = [[[float(v)] for v in q] for q in fine.q]

    def calls():
        for a, b, c in args:
            client.calculateInverseDynamics(scene.body, a, b, c)
        for target in targets:
            client.resetJointStatesMultiDof(scene.body, scene.joint_indices, target)
            for body in scene._obstacle_bodies:
                client.getClosestPoints(scene.body, body, 10.0)

    return calls


SCENARIOS = ("paper-two-link", "paper-elbow", "iiwa-reach")


def evaluation_cost(repeats: int) -> list[dict]:
    """One evaluation (N = 50, 200) against the raw PyBullet calls the same samples would need."""
    rows = []
    for scenario in SCENARIOS:
        for samples in (50, 200):
            with Problem(scenario, samples=samples) as problem:
                x = problem.initial_x
                evaluation = timed(lambda p=problem, x=x: p.evaluate(x), repeats)
                raw = timed(raw_calls(problem, x, samples), repeats)
            rows.append({"scenario": scenario, "samples": samples, "evaluation": evaluation, "raw_pybullet": raw,
                         "speedup_over_pybullet": raw["median_s"] / evaluation["median_s"]})
    return rows


def batch_throughput(repeats: int) -> list[dict]:
    """Candidates per second of evaluate_batch at B = 1, 16, 64, 256 on one core, and on all of
    them (the batch split among kernel threads), beside the raw PyBullet calls per candidate;
    and a gradient's cost in evaluations."""
    rows = []
    set_kernel_threads(1)
    rng = np.random.default_rng(0)
    for scenario in SCENARIOS:
        with Problem(scenario) as problem:
            z0 = problem.layout.encode(problem.initial_x)
            raw = timed(raw_calls(problem, problem.initial_x, problem.samples), repeats)["median_s"]
            row = {"scenario": scenario, "pybullet_candidates_per_s": 1.0 / raw, "by_batch": []}
            for size in (1, 16, 64, 256):
                Z = np.clip(z0 + 0.1 * rng.normal(size=(size, z0.size)), -1, 1)
                t = timed(lambda p=problem, Z=Z: p.evaluate_batch_normalized(Z), repeats)
                row["by_batch"].append({"batch": size, "candidates_per_s": size / t["median_s"], **t})
                if size > 1:
                    set_kernel_threads(None)
                    t = timed(lambda p=problem, Z=Z: p.evaluate_batch_normalized(Z), repeats)
                    set_kernel_threads(1)
                    row.setdefault("by_batch_threaded", []).append(
                        {"batch": size, "threads": kernel_threads(), "candidates_per_s": size / t["median_s"], **t})
            single = timed(lambda p=problem, z=z0: p.evaluate_normalized(z), repeats)["median_s"]
            gradient = timed(lambda p=problem, z=z0: p.gradient_normalized(z), repeats)["median_s"]
            central = timed(lambda p=problem, z=z0: p.gradient_normalized(z, method="central"), repeats)["median_s"]
            row.update(dimension=int(z0.size), evaluation_s=single, gradient_s=gradient,
                       gradient_in_evaluations=gradient / single, central_gradient_s=central,
                       central_gradient_in_evaluations=central / single, central_points=2 * int(z0.size) + 1)
            rows.append(row)
    set_kernel_threads(None)
    return rows


MESH_SCENARIOS = ("iiwa-reach", "panda-shelf", "panda-table", "panda-can")


def link_geometry(repeats: int, configurations: int) -> dict:
    """The mesh robots' fitted hulls against the enclosing capsules alone (the geometry before):
    evaluate_batch per candidate (B = 64) with each, alternated in one run, and each one's
    slack against PyBullet's meshes (``mesh_check``: median, 95th percentile, maximum, minimum)."""
    from viapoint.env.core.mesh_check import mesh_distances

    cost, rng = [], np.random.default_rng(0)
    for scenario in MESH_SCENARIOS:
        with Problem(scenario) as problem:
            z0 = problem.layout.encode(problem.initial_x)
            Z = np.clip(z0 + 0.1 * rng.normal(size=(64, z0.size)), -1, 1)
            evaluator = problem.evaluator
            hulls = (evaluator.kernel_model, evaluator._model, evaluator.shapes)
            evaluator.drop_hulls()
            capsules = (evaluator.kernel_model, evaluator._model, evaluator.shapes)
            times = {"hulls": [], "capsules": []}
            for _ in range(repeats):
                for name, state in (("hulls", hulls), ("capsules", capsules)):
                    evaluator.kernel_model, evaluator._model, evaluator.shapes = state
                    started = time.perf_counter()
                    problem.evaluate_batch_normalized(Z)
                    times[name].append((time.perf_counter() - started) / 64)
            medians = {name: statistics.median(values) for name, values in times.items()}
            cost.append({"scenario": scenario, "per_candidate_s": medians,
                         "hulls_over_capsules": medians["hulls"] / medians["capsules"]})
    slack = []
    for robot in ("franka-panda", "kuka-iiwa"):
        for geometry in ("hulls", "capsules"):
            bullet, ours = mesh_distances(robot, configurations, seed=11, capsules_only=geometry == "capsules")
            apart = (bullet > 0) & (bullet < 0.2)
            gap = (bullet - ours)[apart]
            slack.append({"robot": robot, "geometry": geometry, "pairs": int(gap.size),
                          "median_m": float(np.median(gap)), "p95_m": float(np.percentile(gap, 95)),
                          "max_m": float(gap.max()), "min_m": float(gap.min()),
                          "missed_contacts": int(((bullet <= 0) & (ours > 0)).sum())})
    return {"evaluation": cost, "slack": slack}


#: The optimisers timed per study variant; the quasi-Newton methods also on central
#: differences, the gradient they had before the adjoint (before/after in one run).
TIMED = (("bfgs", {}), ("bfgs", {"gradient": "central"}), ("lbfgsb", {}), ("lbfgsb", {"gradient": "central"}),
         ("cmaes", {}))


def time_to_solution(repeats: int) -> list[dict]:
    """Each study variant, per optimiser, with the final configuration on the goal (default) and free."""
    rows = []
    for scenario in ("paper-two-link", "paper-elbow"):
        for variant in ("test1", "test2", "test3"):
            for final in ("on-goal", "free"):
                with Problem(scenario, variant=variant, final=final) as problem:
                    for name, options in TIMED:
                        optimizer = name + (f" ({options['gradient']})" if options else "")
                        outcomes: list = []

                        def run(p=problem, o=name, options=options, out=outcomes):
                            out.append(minimize(p, o, seed=0, options=options))

                        wall = timed(run, repeats)
                        result = outcomes[-1]
                        report = problem.report(result.x).metrics
                        rows.append({"scenario": scenario, "variant": variant, "final": final,
                                     "optimizer": optimizer, "wall": wall, "evaluations": result.evaluations,
                                     "wall_time_s": result.wall_time_s,
                                     "status": result.status, "objective": result.objective,
                                     "dense_objective": report["objective"], "collision_free": not report["collision"],
                                     "study_cpu_s": STUDY_CPU_S[scenario][variant]})
    return rows


def no_stall() -> list[dict]:
    """Time + power + position (obstacle weight 0), m = 1 and 2: every optimiser against the best of them."""
    rows = []
    for scenario in ("paper-two-link", "paper-elbow"):
        for m in (1, 2):
            for final in ("on-goal", "free"):
                with Problem(scenario, variant="test2", weights={"obstacle": 0}, via_points=m, final=final) as p:
                    found = {o: minimize(p, o, seed=0).objective for o in ("bfgs", "lbfgsb", "cmaes")}
                best = min(found.values())
                rows.append({"scenario": scenario, "via_points": m, "final": final, "objective": found,
                             "above_best": {o: v / best - 1 for o, v in found.items()}})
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
    """CMA-ES-sized populations evaluated on one thread, split among the kernel threads of one
    process, and on 2 warm worker processes."""
    from viapoint.optimizers.objective import Objective
    from viapoint.optimizers.pool import problem_pool

    with Problem(scenario) as problem:
        rng = np.random.default_rng(0)
        populations = [rng.uniform(-1, 1, (popsize, problem.layout.size)) for _ in range(generations)]

        def run(objective):
            for population in populations:
                objective.batch(population)

        set_kernel_threads(1)
        serial = timed(lambda: run(Objective(problem, 10**9)), 3)
        set_kernel_threads(None)
        threaded = timed(lambda: run(Objective(problem, 10**9)), 3)
        with problem_pool(problem, 2) as pool:
            Objective(problem, 10**9, executor=pool).batch(populations[0])  # start the workers
            parallel = timed(lambda: run(Objective(problem, 10**9, executor=pool)), 3)
    return {"workers_1": serial, "workers_2": parallel, "speedup": serial["median_s"] / parallel["median_s"],
            "threads": kernel_threads(), "threaded": threaded,
            "threads_speedup": serial["median_s"] / threaded["median_s"], "generations": generations,
            "popsize": popsize}


def scaling_figure(result: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    from viapoint.env.motion.figures import save_figure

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


def service(requests_per_client: int = 60) -> list[dict]:
    """Submissions per second and latency against a real server on loopback (1, 8, 20 and 32
    clients in turn; the 1-client round warms the server up: its imports, caches, first job),
    each with two load generators (bench/load.py): keep-alive streams, whose own cost is small,
    and httpx in threads, whose cost on 2 cores is most of the figure."""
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
        time.sleep(3.0)  # past the start-up's background imports: the figures are of a running service
        body = {"scenario": "paper-two-link", "optimizer": {"name": "random"}, "budget": 5}
        rows = []
        for clients in (1, 8, 20, 32):
            for client, measure in (("keep-alive", lambda c=clients: keepalive_round(port, c, requests_per_client,
                                                                                    body)),
                                    ("httpx", lambda c=clients: httpx_round(url, c, requests_per_client, body))):
                load = os.getloadavg()[0]
                rows.append({"client": client, **measure(), "load_1min_before": load,
                             "load_1min_after": os.getloadavg()[0]})
        return rows
    finally:
        process.terminate()
        process.wait(timeout=30)


def env_steps(steps: int = 2000) -> list[dict]:
    """Steps per second of the gymnasium env: one env, SyncVectorEnv and the native vector env."""
    import gymnasium as gym

    from viapoint.env import make_vec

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
    for mode, envs in (("sync", 2), ("async", 2), ("sync", 64), ("vector_entry_point", 2), ("vector_entry_point", 64)):
        vector = make_vec("viapoint/TwoLinkPlanar-v0", envs, vectorization_mode=mode)
        vector.reset(seed=0)
        batches = actions[: steps - steps % envs].reshape(-1, envs, actions.shape[1])
        vector.step(batches[0])
        started = time.perf_counter()
        for batch in batches:
            vector.step(batch)
        rows.append({"mode": "native" if mode == "vector_entry_point" else mode, "envs": envs,
                     "steps_per_s": batches.size / actions.shape[1] / (time.perf_counter() - started)})
        vector.close()
    return rows


def cluster_throughput(jobs: int = 16) -> list[dict]:
    """Jobs per minute of one batch on the local pool (2 workers) and on a Dask cluster of a
    scheduler and 2 single-thread workers started with the ``dask`` command, on this machine."""
    import tempfile

    import httpx

    dask = str(Path(sys.executable).with_name("dask"))
    folder = Path(tempfile.mkdtemp())
    config = {"name": "throughput", "scenarios": ["paper-two-link"], "variants": [{"name": "test2"}],
              "optimizers": [{"name": "random"}], "seeds": jobs, "budget": 600}
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}
    processes: list[subprocess.Popen] = []

    def start(*command: str) -> subprocess.Popen:
        process = subprocess.Popen(command, cwd=folder, env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        processes.append(process)
        return process

    def run_batch(*serve_args: str) -> float:
        port = _free_port()
        server = start(sys.executable, "-m", "viapoint.cli", "serve", "--port", str(port), "--db",
                       str(folder / f"{port}.db"), *serve_args)
        url = f"http://127.0.0.1:{port}"
        try:
            for _ in range(300):
                try:
                    if httpx.get(url + "/health", timeout=1).json()["slots"] == 2:
                        break
                except (httpx.HTTPError, ValueError, KeyError):
                    pass
                time.sleep(0.2)
            with httpx.Client(base_url=url, timeout=60) as client:
                started = time.perf_counter()
                batch_id = client.post("/batches", json=config).json()["id"]
                while client.get(f"/batches/{batch_id}").json()["status"] != "finished":
                    time.sleep(0.05)
                return time.perf_counter() - started
        finally:
            server.terminate()
            server.wait(timeout=30)

    try:
        rows = [{"engine": "local pool, 2 workers", "jobs": jobs, "wall_s": run_batch("--workers", "2")}]
        port = _free_port()
        start(dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")
        for _ in range(2):
            start(dask, "worker", f"tcp://127.0.0.1:{port}", "--nthreads", "1", "--no-nanny", "--no-dashboard")
        rows.append({"engine": "Dask, 2 workers", "jobs": jobs, "wall_s": run_batch("--dask", f"tcp://127.0.0.1:{port}")})
        for row in rows:
            row["jobs_per_min"] = 60 * jobs / row["wall_s"]
        return rows
    finally:
        for process in processes:
            process.kill()
            process.wait(timeout=30)


#: The peers beside the default optimiser in ``durations``: OMPL + toppra, and Drake's trajectory
#: optimisation (issue 31 item 4).
PEERS = ("ompl:RRTConnect", "drake:kto")


#: Runs beside the variants' own in ``durations``: (scenario, variant, via points, budget) of the
#: default optimiser, the ``avoid`` variants on the via points they had before the ramp knots
#: (too few for them: 1, panda-can 2), for issue 31's before and after in one run.
WITHOUT_RAMPS = (("panda-shelf", "avoid", 1, None), ("panda-table", "avoid", 1, None),
                 ("panda-can", "avoid", 2, None), ("iiwa-reach", "avoid", 1, None))


def durations(seeds: int = 1) -> list[dict]:
    """Per 7-DoF scenario and variant, the default optimiser's plan (seed 0 ...) and the OMPL +
    toppra and Drake peers' (``PEERS``): the duration T, its path's time-optimal T_toppra and the
    jerk-bounded retiming, the energy, the verdict and the planning time; the shortest duration
    the problem allows beside them (issue 31's table); then the ``WITHOUT_RAMPS`` runs."""
    from viapoint.optimizers.registry import DEFAULT_OPTIMIZER

    runs = [(scenario, variant, optimizer, optimizer_spec(optimizer).via_points, None)
            for scenario in ("panda-shelf", "panda-table", "panda-can", "iiwa-reach")
            for variant in ("avoid", "balanced") for optimizer in (DEFAULT_OPTIMIZER, *PEERS)]
    runs += [(scenario, variant, DEFAULT_OPTIMIZER, m, budget) for scenario, variant, m, budget in WITHOUT_RAMPS]
    return [row for run in runs for row in _duration_rows(*run, seeds)]


def _duration_rows(scenario: str, variant: str, optimizer: str, via_points: int | None, budget: int | None,
                   seeds: int) -> list[dict]:
    from viapoint.env.motion.retime import executable, retime_plan

    rows = []
    with Problem(scenario, variant=variant, via_points=via_points) as problem:
        for seed in range(seeds):
            started = time.perf_counter()
            x = minimize(problem, optimizer, seed=seed, budget=budget).x
            planning = time.perf_counter() - started
            report = problem.report(x)
            verdict = problem.judge(report, problem.evaluate(x))
            reference = retime_plan(problem, x)
            runnable = executable(problem, reference)
            duration = problem.layout.split(x)[2]
            rows.append({
                "scenario": scenario, "variant": variant, "optimizer": optimizer, "seed": seed,
                "via_points": problem.layout.via_points, "budget": budget,
                "duration_range_s": list(problem.layout.duration_range), "duration_s": duration,
                "time_optimal_duration_s": reference.duration_s,
                "duration_over_time_optimal": duration / reference.duration_s,
                "jerk_bounded_duration_s": None if runnable is reference else runnable.duration_s,
                "energy_J": float(report.metrics["energy_J"]),
                "power_sq_integral": float(report.criteria["power"]),
                "feasible": verdict.feasible, "violations": verdict.violations, "planning_s": planning})
    return rows


def latency(repeats: int = 3) -> dict:
    """What a user waits for a study variant (paper-elbow test2), by default optimiser and BFGS:
    ``viapoint solve`` from process start to exit, split as its own ``time:`` line splits it,
    and ``POST /jobs`` to ``succeeded`` on a warm service (one worker, its problem built by a
    first job), split into the queue, the optimisation and the rest (result, store, poll)."""
    import re
    import tempfile

    import httpx

    out: dict = {"cli": [], "service": []}
    for optimizer in (None, "bfgs"):
        for _ in range(repeats):
            command = [sys.executable, "-m", "viapoint.cli", "solve", "--scenario", "paper-elbow", "--variant",
                       "test2", *(["--optimizer", optimizer] if optimizer else [])]
            started = time.perf_counter()
            printed = subprocess.run(command, capture_output=True, text=True, check=True).stdout
            wall = time.perf_counter() - started
            line = printed.splitlines()[-1]
            parts = {name: float(value) for name, value in re.findall(r"([a-z-]+) (\d+\.\d+) s", line)}
            out["cli"].append({"optimizer": optimizer or "default", "wall_s": wall, "parts_s": parts,
                               "exit_s": wall - float(line.rsplit("; ", 1)[1].split(" s since")[0])})
    folder, port = tempfile.mkdtemp(), _free_port()
    process = subprocess.Popen([sys.executable, "-m", "viapoint.cli", "serve", "--port", str(port), "--db",
                                f"{folder}/latency.db", "--workers", "1"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60) as client:
            for _ in range(200):
                try:
                    client.get("/health")
                    break
                except httpx.HTTPError:
                    time.sleep(0.1)
            for optimizer in ("cmaes-bfgs", "bfgs"):
                body = {"scenario": "paper-elbow", "variant": "test2", "optimizer": {"name": optimizer}}
                for attempt in range(repeats + 1):  # the first builds the worker's problem: not counted
                    started = time.perf_counter()
                    job_id = client.post("/jobs", json=body).json()["id"]
                    while (job := client.get(f"/jobs/{job_id}").json())["status"] not in ("succeeded", "failed"):
                        time.sleep(0.005)
                    wall = time.perf_counter() - started
                    if attempt:
                        queued = job["started"] - job["created"] if job.get("started") else None
                        out["service"].append({"optimizer": optimizer, "post_to_succeeded_s": wall,
                                               "queued_s": queued, "optimisation_s": job["result"]["wall_time_s"]})
    finally:
        process.terminate()
        process.wait(timeout=30)
    return out


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


SECTIONS = ("evaluation_cost", "batch_throughput", "link_geometry", "time_to_solution", "no_stall", "scaling",
            "env_steps", "service", "cluster_throughput", "durations", "latency")


def main() -> int:
    quick = "--quick" in sys.argv
    only = [a.split("=", 1)[1] for a in sys.argv if a.startswith("--only=")]
    wanted = only or list(SECTIONS)
    repeats = 5 if quick else 21
    started = time.perf_counter()
    results = {"machine": machine_info(), "when": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
    runs = {
        "evaluation_cost": lambda: evaluation_cost(repeats),
        "batch_throughput": lambda: batch_throughput(repeats),
        "link_geometry": lambda: link_geometry(repeats, 500 if quick else 1500),
        "time_to_solution": lambda: time_to_solution(1 if quick else 3),
        "no_stall": no_stall,
        "scaling": lambda: scaling(repeats),
        "env_steps": lambda: env_steps(500 if quick else 2000),
        "service": lambda: service(10 if quick else 40),
        "cluster_throughput": lambda: cluster_throughput(8 if quick else 16),
        "durations": durations,
        "latency": lambda: latency(2 if quick else 3),
    }
    results["load_average"] = {}  # the machine is shared: what else ran beside each section
    for name in wanted:
        before = os.getloadavg()
        results[name] = runs[name]()
        results["load_average"][name] = {"before_1_5_15_min": list(before), "after_1_5_15_min": list(os.getloadavg())}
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
             "one evaluation (median ms)    N    evaluation  raw PyBullet calls  speed-up"]
    for r in results["evaluation_cost"]:
        lines.append(f"  {r['scenario']:16s} {r['samples']:6d} {1e3 * r['evaluation']['median_s']:10.3f} "
                     f"{1e3 * r['raw_pybullet']['median_s']:19.3f} {r['speedup_over_pybullet']:9.1f}")
    lines += ["", "evaluate_batch (candidates/s)  PyBullet  B=1     B=16    B=64    B=256   "
              "gradient in evaluations: adjoint / central (D)"]
    for r in results["batch_throughput"]:
        rates = "".join(f"{b['candidates_per_s']:8.0f}" for b in r["by_batch"])
        lines.append(f"  {r['scenario']:16s} {r['pybullet_candidates_per_s']:12.0f} {rates}   "
                     f"{r['gradient_in_evaluations']:.2f} / {r['central_gradient_in_evaluations']:.2f} "
                     f"({r['dimension']})")
        threaded = r.get("by_batch_threaded", [])
        if threaded:
            rates = "".join(f"{b['candidates_per_s']:8.0f}" for b in threaded)
            lines.append(f"    {threaded[0]['threads']} kernel threads {' ' * 21}{rates}")
    geometry = results["link_geometry"]
    lines += ["", "mesh links: per candidate (B=64, ms)  hulls  capsules  ratio"]
    for r in geometry["evaluation"]:
        t = r["per_candidate_s"]
        lines.append(f"  {r['scenario']:34s} {1e3 * t['hulls']:6.3f} {1e3 * t['capsules']:9.3f} "
                     f"{r['hulls_over_capsules']:6.2f}")
    lines += ["  slack vs PyBullet meshes (mm)        median   p95    max    min  missed"]
    for r in geometry["slack"]:
        lines.append(f"  {r['robot']:13s} {r['geometry']:22s} {1e3 * r['median_m']:6.2f} {1e3 * r['p95_m']:6.2f} "
                     f"{1e3 * r['max_m']:6.2f} {1e3 * r['min_m']:6.2f} {r['missed_contacts']:6d}")
    lines += ["", "time to solution            final    optimizer          wall (s)  evals  status     cost     "
              "dense   study CPU (s)"]
    for r in results["time_to_solution"]:
        lines.append(f"  {r['scenario']:15s} {r['variant']} {r['final']:8s} {r['optimizer']:18s} "
                     f"{r['wall']['median_s']:8.3f} {r['evaluations']:6d}  {r['status']:9s} {r['objective']:7.4f} "
                     f"{r['dense_objective']:7.4f} {r['study_cpu_s']:8d}")
    lines += ["", "no stall (obstacle weight 0): % above the best of bfgs / lbfgsb / cmaes"]
    for r in results["no_stall"]:
        lines.append(f"  {r['scenario']:15s} m={r['via_points']} {r['final']:8s} " + "  ".join(
            f"{o} {100 * v:+.1f}%" for o, v in r["above_best"].items()))
    s = results["scaling"]
    lines += ["", "gymnasium env (TwoLinkPlanar-v0)  " + ", ".join(
        f"{r['mode']} x{r['envs']}: {r['steps_per_s']:.0f} steps/s" for r in results["env_steps"])]
    lines += ["", f"evaluation time ~ N^{s['log_log_slope_samples']:.2f} (paper-elbow, N = 25..400); by DoF: "
              + ", ".join(f"{r['dof']}: {1e3 * r['median_s']:.2f} ms" for r in s["by_dof"]),
              "CMA-ES population (24) on 2 workers vs 1: " + ", ".join(
                  f"{k} {v['speedup']:.2f}x" for k, v in s["cmaes_population"].items())
              + "; on the kernel threads of one process vs one: " + ", ".join(
                  f"{k} {v['threads_speedup']:.2f}x" for k, v in s["cmaes_population"].items()), "",
              "service (loopback)  client      clients  submissions/s  p50 (ms)  p99 (ms)  load (1 min)"]
    for r in results["service"]:
        lines.append(f"  {'':18s}{r.get('client', 'httpx'):10s} {r['clients']:9d} {r['per_second']:14.1f} "
                     f"{r['p50_ms']:9.1f} {r['p99_ms']:9.1f} {r.get('load_1min_after', float('nan')):13.2f}")
    if results.get("durations"):
        lines += ["", f"durations of the 7-DoF plans: the default optimiser's and the peers' ({', '.join(PEERS)})"]
    for r in results.get("durations", []):
        lines.append(f"  {r['scenario']} {r['variant']} {r.get('optimizer', '')} ({r.get('via_points', '?')} via "
                     f"points): T {r['duration_s']:.3f} s, T_toppra "
                     f"{r['time_optimal_duration_s']:.3f} s (T / T_toppra {r['duration_over_time_optimal']:.2f}), "
                     f"energy {r.get('energy_J', float('nan')):.1f} J, "
                     f"{'feasible' if r['feasible'] else 'infeasible'}, planned in {r['planning_s']:.1f} s")
    if results.get("latency"):
        lines += ["", "latency, paper-elbow test2 (median s)   wall   start-up  set-up  optimisation  result  exit"]
        for optimizer in ("default", "bfgs"):
            rows = [r for r in results["latency"]["cli"] if r["optimizer"] == optimizer]
            median = {key: statistics.median(r["parts_s"].get(key, 0.0) for r in rows)
                      for key in ("start-up", "set-up", "optimisation", "result")}
            lines.append(f"  viapoint solve, {optimizer:19s} {statistics.median(r['wall_s'] for r in rows):6.2f} "
                         f"{median['start-up']:9.2f} {median['set-up']:7.2f} {median['optimisation']:13.2f} "
                         f"{median['result']:7.2f} {statistics.median(r['exit_s'] for r in rows):5.2f}")
        for optimizer in ("cmaes-bfgs", "bfgs"):
            rows = [r for r in results["latency"]["service"] if r["optimizer"] == optimizer]
            lines.append(f"  warm service POST -> succeeded, {optimizer:10s} "
                         f"{statistics.median(r['post_to_succeeded_s'] for r in rows):6.2f}  (optimisation "
                         f"{statistics.median(r['optimisation_s'] for r in rows):.2f})")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
