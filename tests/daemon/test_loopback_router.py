"""The swarm's loopback router gets a port even when the free port it picked was taken meanwhile."""

from __future__ import annotations

import socket

import pytest

from aicbba_daemon.daemon import router

pytestmark = pytest.mark.zenoh


def test_a_port_taken_between_the_pick_and_the_bind_is_retried_on_another(monkeypatch):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = taken.getsockname()[1]
        picks = iter([busy, router.free_port()])
        monkeypatch.setattr(router, "free_port", lambda host="127.0.0.1": next(picks))
        transport, endpoint = router.loopback_router()
        try:
            assert endpoint != f"tcp/127.0.0.1:{busy}" and not transport.closed
        finally:
            transport.close()


def test_a_given_port_that_is_taken_fails_at_once():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        with pytest.raises(ConnectionError, match="address already in use"):
            router.loopback_router(taken.getsockname()[1])
