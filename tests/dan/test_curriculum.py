"""rfdan's warm-ups as one value (rfdan/dan/curriculum.py): who looks, how many episodes an
iteration collects, and the step count that Table 4 sizes its fine-tuning by."""
from __future__ import annotations

import itertools

from rfdan.dan.agents import AGENT_TABLE, agent_of
from rfdan.dan.config import AGENTS, TrainConfig
from rfdan.dan.curriculum import Curriculum, Phase


def drawn(curriculum: Curriculum, episodes: int) -> list[int]:
    """The batches a run draws, one by one, as rfdan/dan/train.py asks for them."""
    done, batches = 0, []
    while done < episodes:
        batches.append(curriculum.next_batch(done, episodes - done))
        done += batches[-1]
    return batches


def test_the_batches_by_hand():
    # 10 M warm-up episodes of 4 a step, 20 Q warm-up episodes, then batches of 16.
    c = Curriculum(m_warmup_episodes=10, m_warmup_batch=4, q_warmup_episodes=20,
                   batch_episodes=16, learn_batch=8)
    assert drawn(c, 70) == [4, 4, 2, 16, 4, 16, 16, 8]
    assert [c.phase(e) for e in (0, 9, 10, 29, 30)] == [
        Phase.M_WARMUP, Phase.M_WARMUP, Phase.Q_WARMUP, Phase.Q_WARMUP, Phase.AGENT]
    assert c.warm_up_end == 30 and Curriculum(learn_batch=8).warm_up_batch == 8


def test_the_counted_iterations_are_the_drawn_ones():
    for m, mb, q, b, episodes in itertools.product((0, 7, 32), (0, 3), (0, 5, 64), (4, 16),
                                                   (1, 33, 100)):
        c = Curriculum(m_warmup_episodes=m, m_warmup_batch=mb, q_warmup_episodes=q,
                       batch_episodes=b, learn_batch=8)
        assert c.iterations(episodes) == len(drawn(c, episodes)), (m, mb, q, b, episodes)
    config = TrainConfig(episodes=100, m_warmup_episodes=10, batch_episodes=16,
                         updates_per_iteration=3)
    # one M warm-up iteration (10 episodes, under learn_batch 32), then 90 in batches of 16
    assert config.gradient_steps() == 3 * (1 + 6)


def test_every_agent_is_decoded_once():
    assert AGENTS == tuple(AGENT_TABLE)
    assert [a for a in AGENTS if agent_of(a).supervised] == ["infomax"]
    assert [a for a in AGENTS if agent_of(a).p_head] == ["predictive", "infomax"]
    assert agent_of("dense-shared").network == "dense-shared"
