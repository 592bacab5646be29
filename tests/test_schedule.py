import pytest

from torchrl_robust.trainers import UpdateSchedule


def _counts(schedule, steps):
    protagonist = sum(schedule.players(t)[0] for t in range(steps))
    adversary = sum(schedule.players(t)[1] for t in range(steps))
    return protagonist, adversary


@pytest.mark.parametrize("k", [1, 3, 10])
def test_alternate_one_player_per_step(k):
    s = UpdateSchedule(has_adversary=True, update_ratio=k, schedule="alternate")
    steps = 11 * (k + 1)
    assert all(sum(s.players(t)) == 1 for t in range(steps))
    assert _counts(s, steps) == (11 * k, 11)


@pytest.mark.parametrize("k", [1, 3, 10])
def test_extra_adversary_on_top(k):
    s = UpdateSchedule(has_adversary=True, update_ratio=k, schedule="extra")
    steps = 7 * k
    assert _counts(s, steps) == (steps, 7)


def test_no_adversary():
    assert _counts(UpdateSchedule(has_adversary=False, update_ratio=5), 20) == (20, 0)
