"""The CLI runs BLAS with its own thread count (threadpoolctl), 1 by default."""

import pytest
from threadpoolctl import threadpool_info

from glider_adcp_nav import cli


def _blas_threads():
    return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info()
            if lib["user_api"] == "blas"}


def test_blas_threads_context_limits_every_loaded_blas():
    # (2, not 1: the test runs with OPENBLAS_NUM_THREADS=1, which a no-op would keep)
    with cli.blas_threads(2):
        inside = _blas_threads()
    assert inside and set(inside.values()) == {2}


def test_blas_threads_option(monkeypatch):
    seen = []
    monkeypatch.setattr(cli, "blas_threads", lambda n: seen.append(n) or _Null())
    parser = cli.build_parser()
    assert parser.parse_args(["demo"]).blas_threads == 1
    with pytest.raises(SystemExit):
        parser.parse_args(["--blas-threads", "0", "demo"])
    args = parser.parse_args(["--blas-threads", "3", "demo"])
    monkeypatch.setattr(cli.argparse.ArgumentParser, "parse_args", lambda self, a=None: args)
    args._run = lambda a: 0
    assert cli.main([]) == 0 and seen == [3]


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
