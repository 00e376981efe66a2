"""An optimiser's run, and every worker process, hold the BLAS libraries to one thread."""

from __future__ import annotations

from threadpoolctl import threadpool_info, threadpool_limits

from viapoint.optimizers import minimize, spawned_pool


def _blas_threads() -> list[int]:
    return [library["num_threads"] for library in threadpool_info() if library["user_api"] == "blas"]


def test_a_run_holds_blas_to_one_thread_and_gives_the_limits_back(elbow):
    seen: list[list[int]] = []
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        minimize(elbow, "cmaes-bfgs", budget=200, seed=0, callback=lambda _: seen.append(_blas_threads()))
        after = _blas_threads()
    assert len(before) >= 2 and set(before) == {2}  # numpy's OpenBLAS and scipy's
    assert seen and all(threads == [1] * len(before) for threads in seen)
    assert after == before


def test_a_worker_process_holds_blas_to_one_thread():
    with threadpool_limits(limits=2, user_api="blas"), spawned_pool(1) as pool:
        libraries = pool.submit(threadpool_info).result(timeout=60)
    blas = [library["num_threads"] for library in libraries if library["user_api"] == "blas"]
    assert blas and set(blas) == {1}
