"""The per-tick exchange with a submitted policy's worker: one byte each way on the bell, the batch's shape in the
shared block's header, nothing serialised; a control message (a pickle from the evaluating process) only when the
block is new or grows, and for a privileged policy's snapshot."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

from swarm_env.config import EnvConfig

ECHO = '''
import numpy as np


class Echo:
    """Returns each row's first observation, plus 1 on the rows that start an episode."""

    def __init__(self, config):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        out = observation[:, 0].astype(np.float64)
        if episode_start is not None:
            out = out + np.asarray(episode_start, dtype=np.float64)
        return out, state


class Ints:
    def __init__(self, config):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.arange(len(observation), dtype=np.int16), state
'''


@pytest.fixture()
def echo(tmp_path, monkeypatch):
    (tmp_path / "echopkg.py").write_text(textwrap.dedent(ECHO))
    monkeypatch.syspath_prepend(str(tmp_path))
    from swarm_env.evaluation import isolation

    yield isolation
    isolation.shutdown_workers()
    sys.modules.pop("echopkg", None)


def test_a_tick_sends_no_control_message_once_the_block_is_mapped(echo):
    """Five calls of one shape: one control message (the new block's name), then the bell alone; a larger batch maps
    a new block (one more); the answers are the policy's own, episode starts (all, none, per row) included."""
    pol = echo.isolated_policy("echopkg:Echo", EnvConfig(n_robots=4))
    sent = []
    conn = pol.worker.conn
    real = conn.send_bytes
    conn.send_bytes = lambda data: (sent.append(len(data)), real(data))[1]
    rng = np.random.default_rng(0)
    for k in range(5):
        obs = rng.normal(size=(12, 7)).astype(np.float32)
        starts = [None, np.ones(12, bool), np.zeros(12, bool), np.arange(12) % 3 == 0, None][k]
        actions, _ = pol.predict(obs, episode_start=starts)
        want = obs[:, 0].astype(np.float64) + (0.0 if starts is None else starts)
        np.testing.assert_array_equal(actions, want)
    assert len(sent) == 1
    big = rng.normal(size=(50_000, 7)).astype(np.float32)  # larger than the first block
    np.testing.assert_array_equal(pol.predict(big)[0], big[:, 0].astype(np.float64))
    pol.predict(big)
    assert len(sent) == 2


def test_integer_actions_come_back_as_integers(echo):
    pol = echo.isolated_policy("echopkg:Ints", EnvConfig(n_robots=4))
    actions, _ = pol.predict(np.zeros((6, 3), np.float32))
    assert actions.dtype == np.int64 and actions.tolist() == list(range(6))
