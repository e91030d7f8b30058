"""The hidden track's sub-box diagnostic stays inside the train ranges."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from studies.rule_choice_candidates import sub_box


def test_a_sub_box_of_the_train_ranges_is_a_draw_with_its_middles_as_nominal_values():
    out = sub_box("30,34;7,10;0.3,0.4;0.03,0.045")
    assert out["draw"] == (("n_robots", 30, 34), ("period_ticks", 7, 10), ("max_speed_mps", 0.3, 0.4),
                           ("delta_rad", 0.03, 0.045))
    assert (out["n_robots"], out["period_ticks"]) == (32, 8)
    assert out["max_speed_mps"] == pytest.approx(0.35) and out["delta_rad"] == pytest.approx(0.0375)


@pytest.mark.parametrize("box", ["41,52;7,10;0.3,0.4;0.03,0.045",  # robots beyond the train range
                                 "30,34;11,14;0.3,0.4;0.03,0.045",  # periods beyond it
                                 "30,34;7,10;0.3,0.5;0.03,0.045",  # speeds beyond it
                                 "30,34;7,10;0.3,0.4;0.02,0.045",  # a smaller tolerance than it holds
                                 "34,30;7,10;0.3,0.4;0.03,0.045"])  # an empty range
def test_a_box_outside_the_train_ranges_is_refused(box):
    with pytest.raises(ValueError, match="not inside its train range"):
        sub_box(box)


def test_a_box_without_four_ranges_is_refused():
    with pytest.raises(ValueError, match="give 'lo,hi' for each"):
        sub_box("30,34;7,10")


def test_a_checkpoint_spec_replaces_its_stop_margins_and_gate_and_refuses_a_gate_it_cannot_read():
    from studies.rule_choice_candidates import factory
    from swarm_env.config import EnvConfig

    cfg = EnvConfig(n_robots=12, k_hops=2)
    shipped = factory("agents/checkpoints/ppo.zip")(cfg).policy
    assert shipped.stop_gate == {"estimate": 1.0, "ideal": 0.75} and shipped.stop_margin == (0.0, 0.0)
    pol = factory("agents/checkpoints/ppo.zip@0,-1#ideal=0.5")(cfg).policy
    assert pol.stop_gate == {"ideal": 0.5} and pol.stop_margin == (0.0, -1.0)
    assert factory("agents/checkpoints/ppo_nogate.zip#estimate=1")(cfg).policy.stop_gate == {"estimate": 1.0}
    with pytest.raises(ValueError, match="needs the feature 'ideal'"):
        factory("agents/checkpoints/ppo_nogate.zip#ideal=0.5")(cfg)
    with pytest.raises(ValueError, match="b_move,b_rest"):
        factory("agents/checkpoints/ppo.zip@0")(cfg)


def test_a_spec_changes_its_own_copy_so_the_shipped_checkpoint_and_other_specs_keep_theirs():
    """A process shares one network per checkpoint: a spec's margin, gate or envelope must not leak into the
    checkpoint loaded plainly afterwards, nor into another spec of it."""
    from studies.rule_choice_candidates import factory
    from swarm_env.config import EnvConfig

    cfg = EnvConfig(n_robots=12, k_hops=2)
    enveloped = factory("agents/checkpoints/ppo.zip@0,-1#ideal=0.5+envelope")
    first = enveloped(cfg).policy
    gated = factory("agents/checkpoints/ppo.zip#estimate=0.5")(cfg).policy
    plain = factory("agents/checkpoints/ppo.zip")(cfg).policy
    assert plain.stop_gate == {"estimate": 1.0, "ideal": 0.75} and plain.stop_margin == (0.0, 0.0)
    shipped = json.loads(Path("agents/checkpoints/ppo.json").read_text())["policy"]["memory"]["feature_envelope"]
    assert plain.memory["feature_envelope"] == shipped and plain.envelope_index
    assert gated.stop_gate == {"estimate": 0.5} and gated.stop_margin == (0.0, 0.0)
    assert gated.memory["feature_envelope"] == shipped
    assert first.stop_gate == {"ideal": 0.5} and first.stop_margin == (0.0, -1.0)
    assert set(first.memory["feature_envelope"]) == {"reach", "reach_longest", "tolerance"}
    again = enveloped(EnvConfig(n_robots=20, k_hops=1))
    assert again.policy is first and again.inputs.policy is first  # one copy per spec, whatever the config
    with pytest.raises(ValueError, match="'envelope'"):
        factory("agents/checkpoints/ppo.zip+clamp")


def test_choices_are_counted_for_a_rule_choice_checkpoint_and_only_for_one():
    """``--choices``: the share of the live robot-ticks that chose each rule, summing to 1, from the checkpoint's own
    choices (the untrained-like first rule alone would give [1, 0, 0])."""
    from studies.rule_choice_candidates import CHOICES, scores

    out = scores("agents/checkpoints/ppo.zip", "heterogeneous", 1, choices=True)
    share = out["choices"]
    assert len(share) == 3 and sum(share) == pytest.approx(1.0)
    assert share[1] > 0.05 and share[0] > 0.0  # it stops and it moves
    assert "choices" not in scores("agents/checkpoints/ppo.zip", "heterogeneous", 1)
    assert "choices" not in scores("adaptive_heavyball", "heterogeneous", 1, choices=True)
    assert CHOICES == {"on": False, "counts": None}
