"""blas.py: one BLAS thread while a controller is built, put back afterwards."""

from __future__ import annotations

import pytest

from pepper_mpc import blas
from pepper_mpc.config import default_config
from pepper_mpc.controller import Controller

threadpoolctl = pytest.importorskip("threadpoolctl")


def _blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]


def test_one_thread_inside_and_the_count_restored_after() -> None:
    before = _blas_threads()
    with blas.one_thread():
        assert set(_blas_threads()) <= {1}
    assert _blas_threads() == before


def test_controller_construction_runs_on_one_blas_thread(monkeypatch) -> None:
    import pepper_mpc.controller as controller_module

    seen: list[list[int]] = []
    real = controller_module.MPCProblem

    def spy(config):
        seen.append(_blas_threads())  # while the QP's products are built
        return real(config)

    monkeypatch.setattr(controller_module, "MPCProblem", spy)
    Controller(default_config())
    Controller(default_config()).retuned(default_config())
    assert seen and all(set(threads) <= {1} for threads in seen)
