import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", deadline=None, print_blob=True)
settings.load_profile("ci")

import dataclasses  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture
def suite_episodes(monkeypatch):
    """``suite_episodes(name, {scenario id: episodes})``: run a registered suite with fewer episodes (the scenarios
    not named keep theirs); ``suite_episodes(name, entries=[(id, episodes), ...])`` replaces its scenarios."""
    from swarm_env.evaluation import suites

    def shrink(name, episodes=None, entries=None):
        s = suites.SUITES[name]
        scen = tuple(entries) if entries is not None else tuple((i, (episodes or {}).get(i, n)) for i, n in s.scenarios)
        monkeypatch.setitem(suites.SUITES, name, dataclasses.replace(s, scenarios=scen))

    return shrink
